"""One reader per dataset for a whole command: inside a :func:`holding` block, the first
:func:`~dq_datasets.protocol.open_reader` of the dataset opens it and every later one (a view's
table, its task and robot, a pass over the episodes, the filter keys) gets that reader, lent:
closing the lent one does nothing, the block's end closes it. Errors arise where they did
without the block (at the first open).

A command that reads a dataset in several steps (``dq quality run``: scan, metrics, gates,
review decisions; ``dq report``: the same plus subsets and clips) so opens it once, and a LeRobot
folder's parsed data files stay in its reader's bounded cache between the steps. Before writing
into the dataset (filter keys into an HDF5 file: HDF5 refuses to open a file for writing that the
same process holds open for reading) and after it, :func:`release` closes the held reader; the
next open in the block opens a fresh one. Blocks nest (the inner one reuses the outer's reader)
and are per thread and task (a :class:`~contextvars.ContextVar`).

>>> import io
>>> with holding("nowhere.hdf5"):  # stand-in readers: io.StringIO
...     first = lend("nowhere.hdf5", lambda p: io.StringIO(p.name)).getvalue()
...     again = lend("nowhere.hdf5", lambda p: io.StringIO("not opened")).getvalue()
...     other = lend("elsewhere.hdf5", lambda p: io.StringIO(p.name))
>>> first, again, other
('nowhere.hdf5', 'nowhere.hdf5', None)
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from pathlib import Path
from typing import Any, TypeVar, cast

R = TypeVar("R")  # the reader type of the opener (the reader protocol's, for open_reader)

__all__ = ["holding", "lend", "release"]

_HELD: ContextVar[dict[str, Any] | None] = ContextVar("dq_held_readers", default=None)


class _Lent:
    """A held reader lent to one caller: everything but closing goes to the held reader."""

    def __init__(self, reader: Any) -> None:
        self._reader = reader

    def __getattr__(self, name: str) -> Any:
        return getattr(self._reader, name)

    def __contains__(self, demo: object) -> bool:
        return demo in self._reader

    def __enter__(self) -> _Lent:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def close(self) -> None:
        """The block that holds the reader closes it."""


class _Slot:
    """The reader a block holds for one dataset (``None`` until the first open in the block)."""

    def __init__(self) -> None:
        self.reader: Any = None


def _key(path: str | Path) -> str:
    return str(Path(path).resolve())


def _slot(path: str | Path) -> _Slot | None:
    held = _HELD.get()
    return held.get(_key(path)) if held else None


def lend(path: str | Path, opener: Callable[[Path], R]) -> R | None:
    """Inside a :func:`holding` block of ``path``: the block's reader (opened with ``opener`` on the
    first call), lent; elsewhere ``None`` (the caller opens its own)."""
    slot = _slot(path)
    if slot is None:
        return None
    if slot.reader is None:
        slot.reader = opener(Path(path))
    return cast(R, _Lent(slot.reader))


def release(path: str | Path) -> None:
    """Close the reader a :func:`holding` block holds for ``path`` (the next open in the block opens
    a fresh one): before writing into the dataset, and after it, so later reads see what was written."""
    slot = _slot(path)
    if slot is not None and slot.reader is not None:
        reader, slot.reader = slot.reader, None
        reader.close()


@contextlib.contextmanager
def holding(path: str | Path) -> Iterator[None]:
    """For the block, :func:`~dq_datasets.protocol.open_reader` of the dataset at ``path`` opens it
    once, on the first call, and lends that reader to every call; the block's end closes it."""
    from dq_datasets.locate import resolve_dataset
    from dq_datasets.schema import DatasetError

    try:
        resolved = resolve_dataset(path)
    except DatasetError:  # no such dataset: its first open raises, as it would without the block
        resolved = Path(path)
    if _slot(resolved) is not None:  # an outer block holds it already
        yield
        return
    slot = _Slot()
    token = _HELD.set({**(_HELD.get() or {}), _key(resolved): slot})
    try:
        yield
    finally:
        _HELD.reset(token)
        if slot.reader is not None:
            slot.reader.close()
