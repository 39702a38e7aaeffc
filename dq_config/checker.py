"""Read a parsed TOML table key by key, collecting every problem (with its line) instead of
stopping at the first: typed keys (:meth:`Checker.take`), tables, unknown keys, and whole
dataclasses built from a table by their type hints (:meth:`Checker.build`).

>>> from dataclasses import dataclass
>>> from typing import Literal
>>> @dataclass(frozen=True)
... class Train:
...     epochs: int = 10
...     lr: float = 1e-3
...     schedule: Literal["constant", "cosine"] = "constant"
...     hidden: tuple[int, ...] = (64,)
>>> text = '[train]\\nepochs = "ten"\\nschedule = "step"\\nhiden = [1]\\n'
>>> c = Checker(text)
>>> c.build(Train, {"epochs": "ten", "schedule": "step", "hiden": [1]}, ("train",)) is None
True
>>> for p in c.problems: print(p.render("t.toml"))
t.toml:4: train.hiden: unknown key; allowed here: epochs, lr, schedule, hidden
t.toml:2: train.epochs: wrong type: expected int, got 'ten'
t.toml:3: train.schedule: expected one of 'constant', 'cosine', got 'step'
>>> Checker().build(Train, {"lr": 1, "hidden": [8, 8]}, ("train",))
Train(epochs=10, lr=1.0, schedule='constant', hidden=(8, 8))

Given a ``base`` instance, absent keys keep its values; a key without a default is required
unless a ``base`` gives it:

>>> @dataclass(frozen=True)
... class Limits:
...     name: str
...     top: float = 1.0
>>> Checker().build(Limits, {"top": 2}, (), base=Limits("a", 3.0))
Limits(name='a', top=2.0)
>>> c = Checker()
>>> c.build(Limits, {"top": 2}, ()) is None, [p.render("l.toml") for p in c.problems]
(True, ['l.toml: name: missing key'])
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Literal

from dq_config.positions import find_line
from dq_config.problems import Problem

__all__ = ["MISSING", "Checker"]

#: "no default": a key read with ``default=MISSING`` is required.
MISSING: Any = object()


def _kind_name(kinds: tuple[type, ...]) -> str:
    return " or ".join(k.__name__ for k in kinds)


class Checker:
    """Collects problems while reading a parsed TOML table; ``text`` (when given) gives lines."""

    def __init__(self, text: str | None = None) -> None:
        self.text = text
        self.problems: list[Problem] = []

    def line(self, path: tuple[str, ...]) -> int | None:
        return find_line(self.text, path) if self.text else None

    def add(self, path: tuple[str, ...], message: str) -> None:
        self.problems.append(Problem(path, message, self.line(path)))

    # ---------------------------------------------------------------- keys
    def table(self, parent: dict[str, Any], path: tuple[str, ...], key: str, required: bool = False) -> dict[str, Any]:
        """``parent[key]`` as a table (``{}`` when absent or not a table)."""
        value = parent.get(key, MISSING)
        if value is MISSING:
            if required:
                self.add(path + (key,), "missing table")
            return {}
        if not isinstance(value, dict):
            self.add(path + (key,), f"expected a table, got {type(value).__name__}")
            return {}
        return value

    def take(self, table: dict[str, Any], path: tuple[str, ...], key: str, kind: type | tuple[type, ...],
             default: Any = MISSING) -> Any:
        """``table[key]`` if it is of ``kind``; else a problem and ``default`` (``None`` if required)."""
        value = table.get(key, MISSING)
        if value is MISSING:
            if default is MISSING:
                self.add(path + (key,), "missing key")
                return None
            return default
        kinds = kind if isinstance(kind, tuple) else (kind,)
        # bool is an int in Python; a TOML boolean is never a count
        if isinstance(value, bool) and bool not in kinds or not isinstance(value, kinds):
            self.add(path + (key,), f"wrong type: expected {_kind_name(kinds)}, got {value!r}")
            return None if default is MISSING else default
        return value

    def ints(self, table: dict[str, Any], path: tuple[str, ...], key: str, default: Any = MISSING) -> tuple[int, ...] | None:
        """A non-empty list of distinct integers."""
        value = self.take(table, path, key, list, default)
        if value is None or value is default:
            return value
        if not value or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            self.add(path + (key,), f"expected a non-empty list of integers, got {value!r}")
            return None
        if len(set(value)) != len(value):
            self.add(path + (key,), f"repeated values in {value!r}")
        return tuple(value)

    def positive(self, table: dict[str, Any], path: tuple[str, ...], key: str, default: Any = MISSING,
                 minimum: int = 1) -> Any:
        """An integer ``>= minimum``."""
        value = self.take(table, path, key, int, default)
        if isinstance(value, int) and value < minimum:
            self.add(path + (key,), f"must be >= {minimum}, got {value}")
        return value

    def unknown(self, table: dict[str, Any], path: tuple[str, ...], allowed: tuple[str, ...]) -> None:
        """A problem for every key of ``table`` not in ``allowed``."""
        for key in table:
            if key not in allowed:
                self.add(path + (key,), f"unknown key; allowed here: {', '.join(allowed)}")

    # ---------------------------------------------------------------- dataclasses
    def value(self, value: Any, tp: Any, path: tuple[str, ...], *, int_minimum: int | None = None) -> tuple[bool, Any]:
        """``(ok, value)``: ``value`` checked against type hint ``tp`` (``Literal``, ``tuple[X, ...]``,
        ``float`` (ints widen), ``int``, ``str``, ``bool``, ``X | None``); a problem when not ``ok``."""
        origin = typing.get_origin(tp)
        if origin is Literal:
            if value not in typing.get_args(tp):
                self.add(path, f"expected one of {', '.join(map(repr, typing.get_args(tp)))}, got {value!r}")
                return False, None
            return True, value
        if origin in (typing.Union, types.UnionType):
            arms = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(arms) != 1:
                raise TypeError(f"Checker.value: unsupported type {tp}")  # a bug in the caller's dataclass
            return (True, None) if value is None else self.value(value, arms[0], path, int_minimum=int_minimum)
        if origin is tuple:
            if not isinstance(value, (list, tuple)):
                self.add(path, f"wrong type: expected a list, got {value!r}")
                return False, None
            (item,) = [a for a in typing.get_args(tp) if a is not Ellipsis]
            checked = [self.value(v, item, path, int_minimum=int_minimum) for v in value]
            return all(ok for ok, _ in checked), tuple(v for _, v in checked)
        if tp is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                self.add(path, f"wrong type: expected a number, got {value!r}")
                return False, None
            return True, float(value)
        if tp in (int, str, bool):
            if not isinstance(value, tp) or (tp is int and isinstance(value, bool)):
                self.add(path, f"wrong type: expected {tp.__name__}, got {value!r}")
                return False, None
            if tp is int and int_minimum is not None and int(value) < int_minimum:
                self.add(path, f"must be >= {int_minimum}, got {value}")
                return False, None
            return True, value
        raise TypeError(f"Checker.value: unsupported type {tp}")  # a bug in the caller's dataclass

    def build(self, cls: type, table: Any, path: tuple[str, ...], *, int_minimum: int | None = None,
              base: Any = None) -> Any:
        """An instance of dataclass ``cls`` from ``table``, or ``None`` with a problem for every
        unknown key, every value of the wrong type and (without ``base``) every absent key that
        has no default. Absent keys take ``base``'s values when a ``base`` instance is given, else
        the defaults."""
        if not isinstance(table, dict):
            self.add(path, f"expected a table, got {type(table).__name__}")
            return None
        hints = typing.get_type_hints(cls)
        fields = [f for f in dataclasses.fields(cls) if f.init]
        names = tuple(f.name for f in fields)
        before = len(self.problems)
        self.unknown(table, path, names)
        if base is None:
            for f in fields:
                required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
                if required and f.name not in table:
                    self.add(path + (f.name,), "missing key")
        values = {}
        for key, raw in table.items():
            if key in names:
                ok, v = self.value(raw, hints[key], path + (key,), int_minimum=int_minimum)
                if ok:
                    values[key] = v
        if len(self.problems) != before:
            return None
        return cls(**values) if base is None else dataclasses.replace(base, **values)
