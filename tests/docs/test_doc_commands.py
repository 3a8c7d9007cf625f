"""Every command block of README.md and docs/*.md runs (or, marked no-run, parses) against small real data.

The block convention is in tests/docs/_blocks.py. Each doc file runs in its own copy of the workspace, built once
per session from synthetic WOMD files with the real tools; a doc may use these names (relative to its working
directory, which also links the repository's examples/, scripts/ and benchmarks/):

    womd/training.tfrecord-0000{0,1}-of-00002   Scenario-proto TFRecords, 2 synthetic scenes each
    womd/validation.tfrecord-00000-of-00001     Scenario protos, 2 scenes
    womd/testing.tfrecord-00000-of-00001        those 2 scenes cut to the test split's layout (no future)
    ds, ds_wds                                  the training files rasterized at the challenge grid: zarr, webdataset
    runs/tiny/last.pt                           a tiny HOPE-Swin checkpoint for the challenge grid (untrained)
    runs/swin/best.pt, runs/3d/best.pt          tiny HOPE-Swin and HOPE-3D checkpoints (untrained), where the
                                                README's (no-run) training would leave its models
    sub/                                        a challenge submission for ds (its truth, blurred)
    some_ids.txt                                2 scenario ids of ds
    testing_scenario_ids.txt                    the scenario ids of the testing file

Other names (train, val, test, runs/swin, ...) are made by the doc's own commands, in order.
A failure names the file and line of the block, the command and the tail of its output.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from _blocks import ROOT, Block, check_command, commands, read_blocks, scale_down, simple_commands

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINKED = ("examples", "scripts", "benchmarks")
TIMEOUT_S = 240


def _venv_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("MPLBACKEND", "Agg")
    env["OMP_NUM_THREADS"] = env.get("OMP_NUM_THREADS", "2")
    return env


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(argv, cwd=cwd, env=_venv_env(), capture_output=True, text=True, timeout=TIMEOUT_S)


@pytest.fixture(scope="session")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The names the docs use, made with the real tools (see the module docstring)."""
    import numpy as np
    import torch

    from hope_model import create_model
    from hope_model.checkpoint import save_checkpoint
    from occflow_data import open_dataset
    from occflow_data.metrics import GT_COLUMNS, ScenarioPredictionArrays, SubmissionInfo, write_submission_files
    from occflow_data.synth import generate_scenario, write_scenario_tfrecord, write_test_split_tfrecord

    ws = tmp_path_factory.mktemp("docs_workspace")
    womd = ws / "womd"
    womd.mkdir()
    for i in range(2):
        write_scenario_tfrecord(womd / f"training.tfrecord-0000{i}-of-00002", [generate_scenario(0, 2 * i + j)
                                                                             for j in range(2)])
    write_scenario_tfrecord(womd / "validation.tfrecord-00000-of-00001", [generate_scenario(1, j) for j in range(2)])
    write_test_split_tfrecord(womd / "validation.tfrecord-00000-of-00001", womd / "testing.tfrecord-00000-of-00001")
    for out, fmt in (("ds", "zarr"), ("ds_wds", "webdataset")):
        proc = _run(["occflow-data", "-q", "rasterize", *sorted(str(p) for p in womd.glob("training.*")),
                     "--out", out, "--grid", "challenge", "--format", fmt, "--samples-per-shard", "2"], ws)
        assert proc.returncode == 0, proc.stderr
    for name, variant in (("tiny", "swin"), ("swin", "swin"), ("3d", "3d")):
        torch.manual_seed(0)
        args = dict(variant=variant, preset="tiny", grid="challenge")
        save_checkpoint(ws / "runs" / name / ("last.pt" if name == "tiny" else "best.pt"),
                        {"model": create_model(**args).state_dict(), "model_args": args})
    (ws / "testing_scenario_ids.txt").write_text("".join(f"{generate_scenario(1, j).scenario_id}\n" for j in range(2)))
    truth = list(open_dataset(ws / "ds", columns=list(GT_COLUMNS)))
    (ws / "some_ids.txt").write_text("".join(t["scenario_id"] + "\n" for t in truth[:2]))
    rng = np.random.default_rng(0)
    noise = 0.1 * rng.random((8, 256, 256))
    preds = [ScenarioPredictionArrays(t["scenario_id"],
                                      np.clip(t["gt_vehicles_observed_occupancy"] * 0.8 + noise, 0, 1),
                                      t["gt_vehicles_occluded_occupancy"] * 0.5, t["gt_vehicles_flow"]) for t in truth]
    write_submission_files(ws / "sub", preds, SubmissionInfo.placeholder("docs-fixture"), num_shards=1)
    return ws


def _tail(text: str, n: int = 30) -> str:
    lines = text.strip().splitlines()
    return "\n".join(lines[-n:])


def _check_no_run(block: Block) -> list[str]:
    """Cheap checks of a block that must not run."""
    errors = []
    if block.lang == "python":
        code = "\n".join(block.lines)
        try:
            compile(code, block.where, "exec")
        except SyntaxError as e:
            return [f"{block.where}: python block does not compile: {e}"]
        imports = [ln for ln in code.splitlines() if re.match(r"^(import|from)\s+\S+", ln)]
        if imports:
            proc = subprocess.run([sys.executable, "-c", "\n".join(imports)], capture_output=True, text=True,
                                  env=_venv_env(), timeout=TIMEOUT_S)
            if proc.returncode != 0:
                errors.append(f"{block.where}: the imports of a no-run python block fail:\n{_tail(proc.stderr)}")
        return errors
    for cmd in commands(block):
        for argv in simple_commands(cmd.text):
            err = check_command(argv)
            if err:
                errors.append(f"{block.path.relative_to(ROOT)}:{cmd.line}: `{cmd.text}`\n  {err}")
    return errors


def _check_help_examples(path: Path) -> list[str]:
    """docs/CLI.md: the example lines of every --help are parsed against the commands (they are help text)."""
    errors = []
    text = path.read_text().splitlines()
    in_examples, pending, start = False, "", 0
    for i, line in enumerate(text, start=1):
        s = line.strip()
        if s == "Examples:":
            in_examples = True
            continue
        if in_examples and (not s or s.startswith("```") or s.startswith("Options:")):
            in_examples = False
            continue
        if in_examples:
            pending, start = (pending + " " + s, start) if pending else (s, i)
            if pending.endswith("\\"):
                pending = pending[:-1]
                continue
            for argv in simple_commands(pending):
                err = check_command(argv)
                if err:
                    errors.append(f"{path.relative_to(ROOT)}:{start}: help example `{pending.strip()}`\n  {err}")
            pending = ""
    return errors


def _run_block(block: Block, cwd: Path, index: int) -> str | None:
    """Run a block; the error (file:line, command, output tail) or None."""
    if block.lang == "python":
        script = cwd / f".doc_block_{index}.py"
        script.write_text("\n".join(block.lines) + "\n")
        proc = _run([sys.executable, script.name], cwd)
        if proc.returncode != 0:
            return (f"{block.where}: python block exited {proc.returncode}\n--- output ---\n"
                    f"{_tail(proc.stdout + proc.stderr)}")
        return None
    for cmd in commands(block):
        for argv in simple_commands(cmd.text):  # the text as written parses, before it is scaled down to run
            err = check_command(argv)
            if err:
                return f"{block.path.relative_to(ROOT)}:{cmd.line}: `{cmd.text}`\n  {err}"
        small = scale_down(cmd.text)
        proc = _run(["bash", "-o", "pipefail", "-c", small], cwd)
        if proc.returncode != 0:
            ran = "" if small == cmd.text else f" (run as `{small}`)"
            return (f"{block.path.relative_to(ROOT)}:{cmd.line}: `{cmd.text}`{ran} exited {proc.returncode}\n"
                    f"--- output ---\n{_tail(proc.stdout + proc.stderr)}")
    return None


@pytest.mark.parametrize("doc", DOCS, ids=[str(p.relative_to(ROOT)) for p in DOCS])
def test_every_block_of_the_doc_runs(doc: Path, workspace: Path, tmp_path: Path):
    blocks = read_blocks(doc)
    errors = [f"{b.where}: a fenced block without a language (say console, sh, python or text)"
              for b in blocks if not b.lang]
    for b in blocks:
        if b.lang in ("console", "sh", "bash", "shell", "python") and not b.runs:
            errors += _check_no_run(b)
    if doc.name == "CLI.md":
        errors += _check_help_examples(doc)
    cwd = tmp_path / "ws"
    shutil.copytree(workspace, cwd, symlinks=True)
    for name in LINKED:
        (cwd / name).symlink_to(ROOT / name)
    for i, b in enumerate(x for x in blocks if x.runs):
        err = _run_block(b, cwd, i)
        if err:
            errors.append(err)
            break  # later blocks of the file build on this one
    assert not errors, "\n\n".join(errors)


def test_docs_stand_alone():
    """Users have neither the project's contract nor its shared folder: the docs never point there."""
    bad = []
    for doc in DOCS:
        for i, line in enumerate(doc.read_text().splitlines(), start=1):
            if re.search(r"\bSPEC\b|\.\./shared|shared/(SPEC|STYLE|papers|data)", line):
                bad.append(f"{doc.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bad, "pointers to files users do not have:\n" + "\n".join(bad)


def test_the_convention_itself(tmp_path: Path):
    """The parser of the docs: fences, console prompts and continuations, no-run checks that do catch errors."""
    md = tmp_path / "x.md"
    md.write_text("```console\n$ occflow-data validate ds \\\n    --json\n{\"ok\": true}\n```\n\n"
                  "```sh no-run\nhope-predict --checkpoint a.pt b.pt --shards t --out s\n```\n\n```\nuntagged\n```\n")
    blocks = read_blocks(md)
    assert [(b.lang, b.flags, b.line) for b in blocks] == [("console", set(), 1), ("sh", {"no-run"}, 7),
                                                          ("", set(), 11)]
    assert [c.text for c in commands(blocks[0])] == ["occflow-data validate ds --json"]
    assert not blocks[1].runs and blocks[0].runs
    assert "unexpected extra argument" in check_command(simple_commands(commands(blocks[1])[0].text)[0])
    assert check_command(["occflow-data", "inspect", "ds", "--render", "x.png"]) is None
    assert "No such option" in check_command(["occflow-data", "validate", "ds", "--jsn"])
