"""The error surface of every command-line tool (occflow-data, hope-train, hope-predict): whatever fails, the user
gets one line on stderr, "Error: <what, where, why>", and a documented exit code; never a Python traceback
(`--debug` or OCCFLOW_DEBUG=1 prints it too, for a bug report).

Exit codes (docs/BAD_INPUT.md):
    0    success
    1    bad input or data: a file, record and reason (OccflowError, or a tool's own user errors), or a check
         that found faults (validate, read)
    2    usage: an unknown option, a bad value, a missing argument
    3    the system: a file or directory that cannot be read or written (missing, permissions, a full or
         read-only disk), or out of memory
    70   internal error: a bug (its type and message on the line; --debug for the traceback)
    130  interrupted (Ctrl-C, SIGINT); 143 terminated (SIGTERM), 129 hung up (SIGHUP): the command's child processes
         are stopped first, and what it had half written is removed (occflow_data.parallel.lifetime)
"""

from __future__ import annotations

import os
import signal
import sys
import traceback
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import click

from ..errors import OccflowError
from ..parallel.lifetime import Terminated, stop_signal, stop_signals_raise

EXIT_BAD_INPUT, EXIT_USAGE, EXIT_SYSTEM, EXIT_INTERNAL, EXIT_INTERRUPTED = 1, 2, 3, 70, 130
DEBUG_ENV = "OCCFLOW_DEBUG"
_MAX_CHARS = 2000


class ToolError(click.ClickException):
    """The one error type of a tool surface: a one-line message and its exit code.

    Commands raise it for failures they can name better than the mapping below does (e.g. "--strict: ...").
    """

    def __init__(self, message: str, exit_code: int = EXIT_BAD_INPUT):
        super().__init__(one_line(message))
        self.exit_code = exit_code


def one_line(text: str) -> str:
    """`text` with every run of whitespace (newlines included) made one space, at most 2000 characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= _MAX_CHARS else text[: _MAX_CHARS - 3] + "..."


def _os_message(e: OSError) -> str:
    if e.strerror is None:
        return str(e)
    where = e.filename if e.filename2 is None else f"{e.filename} -> {e.filename2}"
    return f"{where}: {e.strerror}" if where is not None else e.strerror


def _without_worker_traceback(text: str) -> str:
    """The message of an error re-raised from a worker process (torch's DataLoader puts the worker's traceback in
    it): its last line, "<Type>: <message>"."""
    if "Original Traceback" not in text:
        return text
    last = [line for line in text.splitlines() if line.strip()][-1]
    return last.split(": ", 1)[1] if ": " in last else last


def tool_error(exc: BaseException, user_errors: tuple[type[BaseException], ...] = ()) -> ToolError:
    """The ToolError an exception that reached a tool's surface stands for (see the module docstring)."""
    if isinstance(exc, ToolError):
        return exc
    if isinstance(exc, click.Abort) and isinstance(exc.__cause__, KeyboardInterrupt):
        exc = exc.__cause__  # click turns Ctrl-C (and a stop signal, lifetime.Terminated) into Abort
    if isinstance(exc, click.UsageError):
        hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        return ToolError(exc.format_message() + hint, EXIT_USAGE)
    if isinstance(exc, click.ClickException):
        return ToolError(exc.format_message(), exc.exit_code)
    if isinstance(exc, (OccflowError, *user_errors)):
        return ToolError(_without_worker_traceback(str(exc)) or type(exc).__name__, EXIT_BAD_INPUT)
    if isinstance(exc, OSError):
        return ToolError(_os_message(exc), EXIT_SYSTEM)
    if isinstance(exc, MemoryError) or _is_out_of_memory(exc):
        detail = "" if isinstance(exc, MemoryError) else f" ({one_line(str(exc))[:300]})"
        return ToolError(f"out of memory{detail}", EXIT_SYSTEM)
    if isinstance(exc, BrokenProcessPool):
        return ToolError("a worker process ended abruptly (killed by a signal, or by the system when memory ran "
                         "out); what was complete is kept: rerun to finish", EXIT_SYSTEM)
    if isinstance(exc, KeyboardInterrupt) and not isinstance(exc, Terminated) and stop_signal() is not None:
        exc = Terminated(stop_signal())  # a library made the stop a plain KeyboardInterrupt (Ray's wait does)
    if isinstance(exc, Terminated) and exc.signum != signal.SIGINT:
        return ToolError(f"stopped by {signal.Signals(exc.signum).name}", exc.exit_code)
    if isinstance(exc, (KeyboardInterrupt, click.Abort)):
        return ToolError("interrupted", EXIT_INTERRUPTED)
    return ToolError(f"internal error (a bug, please report it): {type(exc).__name__}: {exc} "
                     f"(rerun with --debug for the traceback)", EXIT_INTERNAL)


def _is_out_of_memory(exc: BaseException) -> bool:
    """torch's allocation failures: torch.OutOfMemoryError (CUDA), or the RuntimeError of its CPU allocator."""
    if type(exc).__name__ == "OutOfMemoryError":
        return True
    return isinstance(exc, RuntimeError) and ("can't allocate memory" in str(exc) or "out of memory" in str(exc))


def debug_requested(args: list[str] | tuple[str, ...] | None) -> bool:
    """--debug among the arguments (before a "--"), or OCCFLOW_DEBUG set to anything but "" or "0"."""
    if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
        return True
    args = sys.argv[1:] if args is None else list(args)
    return "--debug" in args[: args.index("--")] if "--" in args else "--debug" in args


debug_option = click.option(
    "--debug", is_flag=True, expose_value=False, is_eager=True,
    help=f"On an error, print the Python traceback too (also {DEBUG_ENV}=1).",
)


class OneLineErrors:
    """Mixin for click commands and groups run as programs: every failure becomes one line and an exit code.

    `user_errors`: exception types of the tool's own layers that mean bad input (exit 1) besides OccflowError.
    """

    user_errors: tuple[type[BaseException], ...] = ()

    def main(self, args: Any = None, prog_name: str | None = None, complete_var: str | None = None,
             standalone_mode: bool = True, **extra: Any) -> Any:
        if not standalone_mode:  # embedded: the caller handles exceptions
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            with stop_signals_raise():  # SIGTERM / SIGHUP unwind like Ctrl-C: the command's children are stopped
                rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except SystemExit:
            raise
        except BaseException as exc:
            err = tool_error(exc, self.user_errors)
            if debug_requested(args):
                traceback.print_exception(exc, file=sys.stderr)
            click.echo(f"Error: {err.message}", err=True)
            sys.exit(err.exit_code)
        sys.exit(rv if isinstance(rv, int) else 0)


class Group(OneLineErrors, click.Group):
    """A click group with the one-line error surface."""


class Command(OneLineErrors, click.Command):
    """A click command with the one-line error surface."""
