"""Line numbers of keys in a TOML text (``tomllib`` parses values but keeps no positions).

A small scan is enough for DQ's config files (recipes, training configs, study configs): it follows table headers (``[a.b]``,
``[[a]]``) and ``key = value`` lines, quoted or bare, dotted or not. An error about
``("conditions", "short", "filter")`` then points at the line of ``filter = ...`` inside
``[conditions.short]``; when the key itself is absent (a missing required key) it points at the
table's header. Hand-written because the one TOML library that keeps positions (tomlkit) is not a
dependency, and the scan is thirty lines.

>>> text = '[study]\\nseeds = [0]\\n\\n[conditions.short]\\ndataset = "mh"\\nfilter = "x"\\n'
>>> find_line(text, ("conditions", "short", "filter")), find_line(text, ("conditions", "short", "n"))
(6, 4)
>>> find_line(text, ("nothing",)) is None
True
"""

from __future__ import annotations

import re

__all__ = ["find_line", "split_dotted"]

_HEADER = re.compile(r"^\s*\[\[?\s*(?P<name>[^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*(?P<key>(?:\"[^\"]*\"|'[^']*'|[A-Za-z0-9_-]+)(?:\s*\.\s*(?:\"[^\"]*\"|'[^']*'|[A-Za-z0-9_-]+))*)\s*=")


def split_dotted(name: str) -> tuple[str, ...]:
    """``'a."b.c".d'`` -> ``('a', 'b.c', 'd')`` (TOML dotted keys with quoted parts)."""
    parts = re.findall(r"\"([^\"]*)\"|'([^']*)'|([^.\s\"']+)", name)
    return tuple(a or b or c for a, b, c in parts)


def find_line(text: str, path: tuple[str, ...]) -> int | None:
    """1-based line of the deepest prefix of ``path`` found in ``text``, or ``None``."""
    table: tuple[str, ...] = ()
    best: tuple[int, int] | None = None  # (matched depth, line)
    for lineno, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            table = split_dotted(header.group("name"))
            full = table
        else:
            key = _KEY.match(line)
            if not key:
                continue
            full = table + split_dotted(key.group("key"))
        depth = _common(full, path)
        # a line counts only if it is inside the path (not a sibling that shares a prefix)
        inside = depth in (len(full), len(path))
        if inside and (best is None or depth > best[0]):
            best = (depth, lineno)
    return best[1] if best and best[0] > 0 else None


def _common(a: tuple[str, ...], b: tuple[str, ...]) -> int:
    n = 0
    for x, y in zip(a, b):
        if x != y:
            break
        n += 1
    return n
