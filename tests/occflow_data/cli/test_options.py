"""The options every command shares: -q before or after the command, WARNING logs by default, progress bars."""

from __future__ import annotations

import io
import logging
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from occflow_data.cli.main import cli
from occflow_data.cli.options import Progress


@pytest.fixture()
def records(tmp_path: Path) -> Path:
    path = tmp_path / "s.tfrecord"
    assert CliRunner().invoke(cli, ["synth", "--out", str(path), "--scenarios", "1"]).exit_code == 0
    return path


def test_quiet_means_the_same_before_and_after_the_command(records: Path, tmp_path: Path):
    args = [str(records), "--grid", "challenge"]
    before = CliRunner().invoke(cli, ["-q", "rasterize", *args, "--out", str(tmp_path / "a")])
    after = CliRunner().invoke(cli, ["rasterize", *args, "--out", str(tmp_path / "b"), "--quiet"])
    short = CliRunner().invoke(cli, ["rasterize", *args, "--out", str(tmp_path / "c"), "-q"])
    assert before.exit_code == after.exit_code == short.exit_code == 0
    assert before.output == after.output == short.output == ""
    for cmd in ("validate", "evaluate", "inspect", "rasterize"):
        assert "-q, --quiet" in CliRunner().invoke(cli, [cmd, "--help"]).output, cmd
    loud = CliRunner().invoke(cli, ["validate", str(tmp_path / "a")])
    hushed = CliRunner().invoke(cli, ["validate", "-q", str(tmp_path / "a")])
    assert loud.output == hushed.output and "0 faults" in hushed.output  # results still print


@pytest.mark.parametrize("flags, after, level", [
    ([], [], logging.WARNING), (["-v"], [], logging.INFO), (["-vv"], [], logging.DEBUG), (["-q"], [], logging.ERROR),
    ([], ["-q"], logging.ERROR), (["-v"], ["-q"], logging.INFO),  # -v still picks the log level; -q drops the bars
])
def test_log_level(flags, after, level, records: Path, tmp_path: Path):
    root = logging.getLogger()
    saved = root.level
    try:
        res = CliRunner().invoke(cli, [*flags, "rasterize", str(records), "--out", str(tmp_path / "d"), *after])
        assert res.exit_code == 0, res.output
        assert root.level == level
    finally:
        root.setLevel(saved)


def test_hope_commands_log_warnings_by_default():
    from hope_model.cli import _setup_logging

    root = logging.getLogger()
    saved = root.level
    try:
        _setup_logging(False)
        assert root.level == logging.WARNING
        _setup_logging(False, 1)
        assert root.level == logging.INFO
        _setup_logging(True, 2)
        assert root.level == logging.ERROR
    finally:
        root.setLevel(saved)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("quiet, terminal, shown", [(False, True, True), (True, True, False), (False, False, False)])
def test_progress_bar_only_on_a_terminal_and_not_with_quiet(monkeypatch, quiet, terminal, shown):
    err = _Terminal() if terminal else io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    with click.Context(click.Command("x"), obj={"quiet": quiet}) as ctx:
        with Progress("validate", "sample", ctx) as bar:
            for i in range(1, 4):
                bar(i, 3)
    assert ("validate" in err.getvalue() and "/3 " in err.getvalue()) is shown  # the bar knows its total
