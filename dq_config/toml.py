"""Read a TOML config: the text (kept for line numbers) and the parsed table, with one mapping of
what can go wrong (missing or unreadable file, not UTF-8, not TOML) to :class:`ConfigUnreadable`
or the subclass the caller names.

>>> parse_toml('a = 1', "x.toml")
{'a': 1}
>>> try:
...     parse_toml('a = \\n', "x.toml")
... except ConfigUnreadable as exc:
...     exc.problems[0].line, exc.problems[0].message.startswith("not valid TOML")
(1, True)
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

from dq_config.problems import ConfigUnreadable, Problem

__all__ = ["parse_toml", "read_toml"]


def parse_toml(text: str, file: str | Path, *, error: type[ConfigUnreadable] = ConfigUnreadable) -> dict[str, Any]:
    """``text`` parsed; invalid TOML raises ``error`` with the line ``tomllib`` reports."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        at = re.search(r"at line (\d+)", str(exc))
        raise error(file, [Problem((), f"not valid TOML: {exc}", int(at.group(1)) if at else None)]) from None


def read_toml(path: str | Path, *, error: type[ConfigUnreadable] = ConfigUnreadable) -> tuple[str, dict[str, Any]]:
    """The UTF-8 text of ``path`` and its parsed table; anything unreadable raises ``error``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(path, [Problem((), f"cannot read: {exc.strerror or exc}")]) from None
    except UnicodeDecodeError as exc:
        raise error(path, [Problem((), f"not UTF-8 text: {exc}")]) from None
    return text, parse_toml(text, path, error=error)
