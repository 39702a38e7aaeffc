"""The one place the ``dq`` command maps DQ's errors to what a user sees.

Every subcommand runs inside :class:`DQGroup`: a :class:`~dq_errors.DQError` becomes one line on
stderr (``dq: error: <message>``, no traceback) and an exit status of
:data:`EXIT_UNREADABLE` (2) for input that cannot be read as what it claims to be
(:class:`~dq_errors.UnreadableInput`, a missing or corrupt dataset) or :data:`EXIT_FAILED` (1)
for every other refused operation (bad argument, existing output, unknown task...). Anything
else is a bug in DQ and keeps its traceback.
"""

from __future__ import annotations

from typing import Any

import typer
from typer.core import TyperGroup

from dq_errors import DQError, UnreadableInput

__all__ = ["DQGroup", "EXIT_FAILED", "EXIT_UNREADABLE", "exit_code", "one_line"]

EXIT_FAILED = 1
EXIT_UNREADABLE = 2
_MAX_MESSAGE = 2000


def exit_code(exc: DQError) -> int:
    """The exit status for ``exc``: 2 for unreadable input, else 1."""
    return EXIT_UNREADABLE if isinstance(exc, UnreadableInput) else EXIT_FAILED


def one_line(exc: BaseException) -> str:
    """``exc``'s message on one line (newlines folded, bounded length)."""
    text = " ".join(str(exc).split())
    return text if len(text) <= _MAX_MESSAGE else text[:_MAX_MESSAGE] + " ..."


class DQGroup(TyperGroup):
    """The root command group: runs a subcommand and maps a DQError to one stderr line + exit code."""

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except DQError as exc:
            typer.echo(f"dq: error: {one_line(exc)}", err=True)
            raise typer.Exit(exit_code(exc)) from None
