"""The one place the ``dq`` command maps DQ's errors to what a user sees.

Every subcommand runs inside :class:`DQGroup`: a :class:`~dq_errors.DQError` becomes one line on
stderr (``dq: error: <message>``, no traceback) and an exit status of
:data:`EXIT_UNREADABLE` (2) for input that cannot be read as what it claims to be
(:class:`~dq_errors.UnreadableInput`, a missing or corrupt dataset) or :data:`EXIT_FAILED` (1)
for every other refused operation (bad argument, existing output, unknown task...). A Ctrl-C
(SIGINT) ends the command with one line and :data:`EXIT_INTERRUPTED` (130, the shell's 128 +
SIGINT), also when it arrived inside compiled code that reports it wrapped in another exception
(numba's dispatcher raises ``SystemError`` with the ``KeyboardInterrupt`` as its cause). Anything
else is a bug in DQ and keeps its traceback.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import typer
from typer.core import TyperGroup

from dq_errors import DQError, UnreadableInput

__all__ = ["DQGroup", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_UNREADABLE", "exit_code", "interrupted", "one_line"]

EXIT_FAILED = 1
EXIT_UNREADABLE = 2
EXIT_INTERRUPTED = 130
_MAX_MESSAGE = 2000


def exit_code(exc: DQError) -> int:
    """The exit status for ``exc``: 2 for unreadable input, else 1."""
    return EXIT_UNREADABLE if isinstance(exc, UnreadableInput) else EXIT_FAILED


def one_line(exc: BaseException) -> str:
    """``exc``'s message on one line (newlines folded, bounded length)."""
    text = " ".join(str(exc).split())
    return text if len(text) <= _MAX_MESSAGE else text[:_MAX_MESSAGE] + " ..."


def interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is a ``KeyboardInterrupt`` or was caused by one (its cause/context chain)."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


class DQGroup(TyperGroup):
    """The root command group: runs a subcommand and maps a DQError to one stderr line + exit code."""

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except DQError as exc:
            if interrupted(exc):
                _interrupted()
            typer.echo(f"dq: error: {one_line(exc)}", err=True)
            raise typer.Exit(exit_code(exc)) from None
        except (KeyboardInterrupt, Exception) as exc:
            if interrupted(exc):
                _interrupted()
            raise


def _interrupted() -> None:
    """Say so and end the process now. Files are closed by then (every writer closes in a
    ``finally``); the interpreter's exit handlers are skipped: after an interrupt, the one that
    joins concurrent.futures' manager threads can wait forever on a lock the interrupt left held."""
    typer.echo("\ndq: interrupted: finished episodes and files are kept (rerun the same command to "
               "continue where it can)", err=True)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)
