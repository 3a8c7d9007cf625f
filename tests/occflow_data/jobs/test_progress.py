"""JobProgress: scene counts from task messages and completions, and the bar's text."""

from __future__ import annotations

import io
import queue
import time

from occflow_data.jobs.progress import JobProgress, QueueReporter


def test_counts_from_messages_and_completions(monkeypatch):
    q = queue.SimpleQueue()
    progress = JobProgress(total_files=3, done_files=1, progress_queue=q, enabled=False)
    report_a, report_b = QueueReporter(q, "a"), QueueReporter(q, "b")
    report_a(1)
    report_a(2)
    report_b(5)
    deadline = time.monotonic() + 5
    while progress.scenes != 7 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert progress.scenes == 7
    progress.task_done("a", 3)
    report_a(2)  # a late message never lowers a count
    time.sleep(0.5)
    assert progress.scenes == 8
    progress.close()


def test_bar_shows_files_scenes_and_rate(monkeypatch):
    import tqdm

    buf = io.StringIO()
    original = tqdm.tqdm

    monkeypatch.setattr("occflow_data.jobs.progress.tqdm", lambda **kw: original(file=buf, **kw))
    with JobProgress(total_files=2, progress_queue=None) as progress:
        progress.task_done("a", 4)
        progress.task_done("b", 2)
    text = buf.getvalue()
    assert "2/2" in text and "6 scenes" in text and "scenes/s" in text
