"""Options every occflow-data command shares: -q/--quiet (here or on the group) and progress bars on stderr."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable

import click

QUIET_HELP = "No progress bars; log only errors unless -v is given (results still print)."


def _set_quiet(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    if value:
        obj = ctx.ensure_object(dict)
        obj["quiet"] = True
        if not obj.get("verbose"):  # an explicit -v still chooses the log level
            logging.getLogger().setLevel(logging.ERROR)


def quiet_option(f: Callable) -> Callable:
    """-q/--quiet on a subcommand: the same as `occflow-data -q COMMAND`."""
    return click.option("-q", "--quiet", is_flag=True, expose_value=False, is_eager=True, callback=_set_quiet,
                        help=QUIET_HELP)(f)


def is_quiet(ctx: click.Context | None = None) -> bool:
    """Whether -q/--quiet was given to the group or the command."""
    ctx = ctx or click.get_current_context(silent=True)
    return bool(ctx is not None and (ctx.find_object(dict) or {}).get("quiet"))


class Progress:
    """A tqdm bar on stderr, off with -q or when stderr is not a terminal; call it with (done, total)."""

    def __init__(self, desc: str, unit: str = "sample", ctx: click.Context | None = None):
        from tqdm import tqdm

        self._bar = tqdm(desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True, leave=False,
                         disable=True if is_quiet(ctx) else None)

    def __call__(self, done: int, total: int | None = None) -> None:
        if total is not None and self._bar.total != total:
            self._bar.total = total
            self._bar.refresh()
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
