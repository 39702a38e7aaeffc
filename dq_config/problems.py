"""What is wrong in a config file: :class:`Problem` (key path, message, line) and the two errors.

>>> err = ConfigProblems("a.toml", [Problem(("train", "lr"), "expected float, got 'x'", 3), Problem((), "no name")])
>>> print(err)
2 problem(s) in config a.toml:
  a.toml: (top level): no name
  a.toml:3: train.lr: expected float, got 'x'
>>> isinstance(ConfigUnreadable("a.toml", []), (UnreadableInput, InvalidArgument))
True
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from dq_errors import InvalidArgument, UnreadableInput

__all__ = ["ConfigProblems", "ConfigUnreadable", "Problem", "dotted"]


def dotted(path: tuple[str, ...]) -> str:
    """``("conditions", "short", "n")`` -> ``conditions.short.n``."""
    return ".".join(path)


@dataclass(frozen=True)
class Problem:
    """One thing wrong in a config: the key path, what is wrong, and its line (when found)."""

    path: tuple[str, ...]
    message: str
    line: int | None = None

    def render(self, file: str | Path, key=dotted) -> str:  # noqa: ANN001 - a key-path renderer
        where = f"{file}:{self.line}" if self.line else str(file)
        return f"{where}: {key(self.path) if self.path else '(top level)'}: {self.message}"


class ConfigProblems(InvalidArgument):
    """A config whose content cannot be used; ``problems`` lists every problem found, by line.

    Subclasses name the kind of config (``what``) and may write key paths their own way
    (:meth:`render_key`).
    """

    what = "config"

    def __init__(self, file: str | Path, problems: Iterable[Problem]) -> None:
        self.file = Path(file)
        self.problems = sorted(problems, key=lambda p: (p.line or 0, p.path))
        lines = "\n  ".join(p.render(file, self.render_key) for p in self.problems)
        super().__init__(f"{len(self.problems)} problem(s) in {self.what} {file}:\n  {lines}")

    @staticmethod
    def render_key(path: tuple[str, ...]) -> str:
        return dotted(path)


class ConfigUnreadable(ConfigProblems, UnreadableInput):
    """A config file that cannot be read, is not UTF-8 text or is not valid TOML (CLI exit 2)."""
