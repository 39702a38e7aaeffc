"""The progress-bar columns every long ``dq`` command shows (description, bar, n/N, a note, times)."""

from __future__ import annotations

from rich.progress import BarColumn, MofNCompleteColumn, ProgressColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn


def progress_columns(note: str) -> tuple[ProgressColumn, ...]:
    """Columns for ``rich.progress.Progress``; ``note`` is a template such as ``"failed {task.fields[failed]}"``."""
    return (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn(note),
            TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
