"""Fenced blocks of the user docs, the commands in them, and a cheap check of a command line against our CLIs.

The convention every fenced block of README.md and docs/*.md follows (tests/docs/test_doc_commands.py runs them):

- Every fence names its language, so no command can hide in an untagged block.
- ```console: lines starting with "$ " are commands (a trailing backslash continues one onto the next line); the
  other lines are sample output and are not compared.
- ```sh (or bash, shell): every line that is not blank or a comment is a command (backslash continues).
- ```python: the block runs as a script of its own.
- Any other language (text, json, toml, ...) is not a command and does not run.
- "no-run" after the language (```console no-run, ```python no-run) marks a block that must not run (hours of
  training, a cluster, the network, writing into the repository); it is still checked cheaply: every command of
  ours (occflow-data, hope-train, hope-predict, python -m hope_model.cli, torchrun -m
  hope_model.cli, make TARGET, python FILE) is parsed against the real CLI -- unknown options, bad choices or
  numbers, missing or extra arguments fail -- and a python block is compiled and its imports run.

Blocks run in order, one doc file at a time, in a scratch directory holding the names the docs use (see
tests/docs/test_doc_commands.py). The docs show real settings; before a shell command runs, `scale_down` makes it
small -- `--grid paper` becomes `--grid challenge` (`av2-paper` `av2`), `--preset paper` `--preset tiny`,
`--max-steps N` 2 steps, `--workers N` at most 2, `--device cuda...` `--device cpu` -- while the cheap check above
parses the text as written.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import click

SHELL_LANGS = {"console", "sh", "bash", "shell"}
RUN_LANGS = SHELL_LANGS | {"python"}
FENCE = re.compile(r"^(\s*)(`{3,}|~{3,})(.*)$")
SCALE_DOWN = (
    (re.compile(r"--grid(=|\s+)paper\b"), r"--grid\1challenge"),
    (re.compile(r"--grid(=|\s+)av2-paper\b"), r"--grid\1av2"),
    (re.compile(r"--preset(=|\s+)paper\b"), r"--preset\1tiny"),
    (re.compile(r"--max-steps(=|\s+)\d+"), r"--max-steps\g<1>2"),
    (re.compile(r"--workers(=|\s+)(?:[3-9]|\d{2,})\b"), r"--workers\g<1>2"),
    (re.compile(r"--device(=|\s+)cuda(:\d+)?"), r"--device\1cpu"),
)
ROOT = Path(__file__).resolve().parents[2]


@dataclass
class Block:
    """A fenced block: where it starts (1-based line of the fence), its language, flags and body lines."""

    path: Path
    line: int
    lang: str
    flags: set[str]
    lines: list[str] = field(default_factory=list)

    @property
    def runs(self) -> bool:
        return self.lang in RUN_LANGS and "no-run" not in self.flags

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def read_blocks(path: Path) -> list[Block]:
    """Every fenced block of a markdown file (ValueError for a fence that is never closed)."""
    blocks: list[Block] = []
    current: Block | None = None
    fence, indent = "", 0
    for i, text in enumerate(path.read_text().splitlines(), start=1):
        m = FENCE.match(text)
        if current is None:
            if m:
                info = m.group(3).strip().split()
                current = Block(path, i, info[0].lower() if info else "", set(info[1:]))
                fence, indent = m.group(2), len(m.group(1))
        elif m and m.group(2).startswith(fence[0] * len(fence)) and not m.group(3).strip():
            blocks.append(current)
            current = None
        else:  # a block inside a list item is indented with it: its code is not
            current.lines.append(text[indent:] if text[:indent].strip() == "" else text.lstrip())
    if current is not None:
        raise ValueError(f"{path}:{current.line}: a fenced block is never closed")
    return blocks


@dataclass(frozen=True)
class Command:
    """One shell command of a block: its line in the doc and its text (continuations joined)."""

    line: int
    text: str


def commands(block: Block) -> list[Command]:
    """The shell commands of a console/sh block."""
    out: list[Command] = []
    pending: list[str] = []
    start = 0
    for j, raw in enumerate(block.lines):
        line_no = block.line + 1 + j
        text = raw.rstrip()
        if pending:
            pending.append(text.lstrip("> ").strip() if block.lang == "console" else text.strip())
        elif block.lang == "console":
            if not text.lstrip().startswith("$ "):
                continue
            pending, start = [text.lstrip()[2:].strip()], line_no
        else:
            if not text.strip() or text.lstrip().startswith("#"):
                continue
            pending, start = [text.strip()], line_no
        if pending[-1].endswith("\\"):
            pending[-1] = pending[-1][:-1].rstrip()
            continue
        out.append(Command(start, " ".join(p for p in pending if p)))
        pending = []
    if pending:
        out.append(Command(start, " ".join(pending)))
    return out


def scale_down(text: str) -> str:
    """A shell command with the settings that take hours or a GPU replaced by small ones (see the module doc)."""
    for pattern, repl in SCALE_DOWN:
        text = pattern.sub(repl, text)
    return text


def simple_commands(text: str) -> list[list[str]]:
    """The argv of each simple command of a shell line (split at | && || ; and without redirections)."""
    lex = shlex.shlex(text, posix=True, punctuation_chars=";&|<>")
    lex.whitespace_split = True
    lex.commenters = "#"
    parts: list[list[str]] = [[]]
    skip_next = False
    for tok in lex:
        if skip_next:
            skip_next = False
            continue
        if tok in ("|", "||", "&&", ";", "&"):
            parts.append([])
        elif tok in (">", ">>", "<", "2>", "&>", ">&"):
            skip_next = True
        else:
            parts[-1].append(tok)
    return [p for p in parts if p]


def _convert(param: click.Parameter, value, ctx: click.Context) -> None:
    """Convert a parsed value where the type can be checked without the file system (choices, numbers)."""
    t = param.type
    if isinstance(t, (click.Choice, click.types._NumberRangeBase)) or t in (click.INT, click.FLOAT, click.BOOL):
        for v in value if isinstance(value, (list, tuple)) else [value]:
            if v is not None:
                t.convert(v, param, ctx)


def check_click_args(cmd: click.Command, prog: str, args: list[str]) -> None:
    """Parse `args` as `cmd` would (recursing into groups) without running it or touching the file system.

    Raises:
        click.UsageError: an unknown option, a missing value or argument, an extra argument, a bad choice or number.
    """
    ctx = click.Context(cmd, info_name=prog)
    parser = cmd._make_parser(ctx) if hasattr(cmd, "_make_parser") else cmd.make_parser(ctx)
    opts, rest, _ = parser.parse_args(list(args))
    if any(a in ("-h", "--help") for a in args[:1]) or opts.get("help"):
        return
    for p in cmd.params:
        if p.name not in opts or opts[p.name] is None:
            if p.required and not isinstance(cmd, click.Group):
                raise click.MissingParameter(ctx=ctx, param=p)
            continue
        _convert(p, opts[p.name], ctx)
    if isinstance(cmd, click.Group):
        if not rest:
            return
        sub = cmd.get_command(ctx, rest[0])
        if sub is None:
            raise click.UsageError(f"No such command {rest[0]!r}.", ctx)
        check_click_args(sub, f"{prog} {rest[0]}", rest[1:])
    elif rest:
        raise click.UsageError(f"Got unexpected extra argument(s) ({' '.join(rest)})", ctx)


def _ours() -> dict[str, click.Command]:
    from hope_model.cli import main as hope_main
    from hope_model.cli import predict_main, train_main
    from occflow_data.cli.main import cli

    return {"occflow-data": cli, "hope-train": train_main, "hope-predict": predict_main, "hope_model.cli": hope_main}


def check_command(argv: list[str]) -> str | None:
    """Check one simple command without running it: our CLIs parsed, make targets dry-run, python files present.

    Returns an error message, or None when the command is fine or not ours (pip, ray, tar, ... are not checked).
    """
    import subprocess

    ours = _ours()
    prog = Path(argv[0]).name
    try:
        if prog in ours:
            check_click_args(ours[prog], prog, argv[1:])
        elif prog == "torchrun" or prog.startswith("python"):
            if "-m" in argv:
                module = argv[argv.index("-m") + 1]
                rest = argv[argv.index("-m") + 2 :]
                if module in ours:
                    check_click_args(ours[module], module, rest)
                elif module.startswith("benchmarks."):  # a benchmark script, run as a module from the root
                    if not (ROOT / (module.replace(".", "/") + ".py")).is_file():
                        return f"{module} does not exist"
                elif module not in ("pytest", "venv"):
                    return f"unknown module {module!r} (teach tests/docs/_blocks.check_command about it)"
            elif prog.startswith("python") and len(argv) > 1 and argv[1].endswith(".py"):
                if not (ROOT / argv[1]).is_file():
                    return f"{argv[1]} does not exist"
        elif prog == "make":
            targets = [a for a in argv[1:] if not a.startswith("-") and "=" not in a]
            proc = subprocess.run(["make", "-n", *targets], cwd=ROOT, capture_output=True, text=True)
            if proc.returncode != 0:
                return f"make -n {' '.join(targets)} fails: {proc.stderr.strip()[-500:]}"
    except click.UsageError as e:
        return e.format_message()
    return None
