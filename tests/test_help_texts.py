"""Every option of every command says what it does; the help names only what exists; bars only on a terminal."""

from __future__ import annotations

import re

import click
import pytest
from click.testing import CliRunner

from hope_model import cli as hope_cli
from occflow_data.cli.main import cli


def _commands():
    out = [(("hope-train",), hope_cli.train_main), (("hope-predict",), hope_cli.predict_main)]
    for name, cmd in cli.commands.items():
        out.append((("occflow-data", name), cmd))
    return out


@pytest.mark.parametrize(("path", "cmd"), _commands(), ids=lambda v: " ".join(v) if isinstance(v, tuple) else "")
def test_every_option_has_help_that_says_what_it_is(path, cmd):
    for p in cmd.params:
        if isinstance(p, click.Option):
            text = (p.help or "").strip()
            assert text and not text.startswith("["), (path, p.opts)  # not only "[default: unset]"


@pytest.mark.parametrize(("path", "cmd"), _commands(), ids=lambda v: " ".join(v) if isinstance(v, tuple) else "")
def test_help_names_no_argument_the_command_does_not_have(path, cmd):
    """An upper-case word in the help (NUM, DIR, INPUT) is an argument, an option's value, a doc or a known word."""
    text = CliRunner().invoke(cmd, ["--help"], terminal_width=120).output
    args = {p.name.upper() for p in cmd.params if isinstance(p, click.Argument)}
    args |= {max(p.opts, key=len).lstrip("-").upper() for p in cmd.params if isinstance(p, click.Option)}  # SHARDS
    usage = text.split("Options:")[0]
    known = args | {"INPUT", "OUT", "PATH", "DIR", "DIRECTORY", "FILE", "NAME", "KEY", "VALUE", "JSON", "TOML",
                    "HOST", "PORT", "WOMD", "SDC", "GPU", "CPU", "ID", "TTA", "SWA", "DDP", "AUC", "OPTIONS", "GT",
                    "HOPE", "NNNNN", "SSSSS", "MB", "RGB", "PNG", "GIF", "EPE", "N", "K", "T", "DEBUG", "INFO",
                    "TEXT", "INTEGER", "FLOAT", "RANGE", "BOOLEAN", "NONE", "URL", "AMP", "DATASET"}
    words = {w for w in re.findall(r"\b[A-Z][A-Z_]{2,}\b(?!\.md)", usage) if "_" not in w} - known  # not env vars
    assert not words, (path, words)


def test_grid_choices_say_what_each_preset_is():
    helps = {p.name: p.help for p in cli.commands["rasterize"].params}
    assert "paper = 768 x 768 px over 120 m" in helps["grid"] and "challenge = 256 x 256 px over 80 m" in helps["grid"]
    assert "(default vehicles)" in helps["gt_classes"]


def test_model_tools_show_progress_bars_on_a_terminal_only(monkeypatch):
    monkeypatch.setattr("sys.stderr.isatty", lambda: False, raising=False)
    assert not hope_cli.show_progress(quiet=False)
    monkeypatch.setattr("sys.stderr.isatty", lambda: True, raising=False)
    assert hope_cli.show_progress(quiet=False) and not hope_cli.show_progress(quiet=True)


def test_hope_train_passes_no_bar_to_training_when_stderr_is_not_a_terminal(monkeypatch, tmp_path):
    seen = {}

    def fake_train(cfg):
        seen["progress"] = cfg.progress
        raise SystemExit(0)

    monkeypatch.setattr("hope_model.training.train.train", fake_train)
    # (no dataset here: preflight is tested apart)
    monkeypatch.setattr("hope_model.training.preflight.preflight_train", lambda cfg: None)
    CliRunner().invoke(hope_cli.train_main, ["--shards", str(tmp_path), "--out", str(tmp_path / "run")],
                       standalone_mode=False)
    assert seen == {"progress": False}  # CliRunner's stderr is not a terminal


def test_missing_model_extra_is_exit_1_naming_the_install(monkeypatch, capsys):
    real = hope_cli.importlib.util.find_spec
    monkeypatch.setattr(hope_cli.importlib.util, "find_spec", lambda name: None if name == "torch" else real(name))
    with pytest.raises(SystemExit) as e:
        hope_cli.predict_main.main(["--checkpoint", "x.pt", "--shards", "s", "--out", "o"], prog_name="hope-predict")
    err = capsys.readouterr().err
    assert e.value.code == 1 and "pip install 'occflow[model]'" in err and err.count("\n") == 1
