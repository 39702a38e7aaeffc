"""The one error root of DQ (a leaf package: imports nothing of the project).

Every error DQ raises for bad input or a failed operation derives from :class:`DQError`, so a
caller (and the CLI, in one place) can catch the whole family. A typed error may also subclass
the matching builtin (``class InvalidArgument(DQError, ValueError)``) so ``except ValueError``
keeps working for code written before the root existed.

Layers define their own errors under these (``dq_datasets.schema.DatasetError`` and below,
``dq_policies`` checkpoint errors, rollout errors, ...). Every package may import it, ``dq_envs``
included (which otherwise imports only the kernel pinning and the embodiment schema).

>>> issubclass(InvalidArgument, ValueError) and issubclass(InvalidArgument, DQError)
True
"""

from __future__ import annotations

__all__ = ["DQError", "InvalidArgument", "NotFound", "UnreadableInput"]


class DQError(Exception):
    """Root of every error DQ raises on purpose."""


class InvalidArgument(DQError, ValueError):
    """A caller passed a value DQ cannot use; the message shows the value and how to fix it."""


class NotFound(DQError, LookupError):
    """A named thing (demo, filter key, policy, preset, field) does not exist where it was asked for."""


class UnreadableInput(DQError):
    """An input file or folder cannot be read as what it claims to be (the CLI exits 2 on it)."""
