"""Attribute reads through h5py's low-level API with each attribute's type converted once:
:class:`AttributeReads`.

h5py's ``attrs[name]`` converts the attribute's HDF5 type to a numpy dtype and back on every
read, about a third of its cost; the demos of a file share their attributes' names and types, so
the conversion is cached by name (reused only when ``H5Tequal`` says the type is the same).
Values are what ``attrs[name]`` returns: numpy scalars for scalar attributes, arrays otherwise,
``str`` for variable-length strings; anything unusual (empty dataspace, array-typed) goes
through h5py itself.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import h5py
import numpy as np

__all__ = ["AttributeReads", "AttributeView"]


class AttributeReads:
    """Read the attributes of any object identifier (group, dataset, named type)."""

    def __init__(self) -> None:
        self._types: dict[str, tuple[Any, ...]] = {}

    def count(self, oid: Any) -> int:
        return h5py.h5a.get_num_attrs(oid)

    def read(self, oid: Any, index: int, skip: frozenset[str] = frozenset()) -> tuple[str, Any] | None:
        """``(name, value)`` of attribute number ``index`` of ``oid``; ``None`` when its name is in ``skip``."""
        aid = h5py.h5a.open(oid, index=index)
        name = aid.name.decode("utf-8", "surrogateescape")
        if name in skip:
            return None
        return name, self._value(oid, aid, name)

    def named(self, oid: Any, name: str) -> Any:
        """The value of attribute ``name`` of ``oid`` (``KeyError`` when it has none)."""
        return self._value(oid, h5py.h5a.open(oid, name=_encode(name)), name)

    def _value(self, oid: Any, aid: Any, name: str) -> Any:
        tid, known = aid.get_type(), self._types.get(name)
        if known is None or not tid == known[0]:
            dtype = aid.dtype
            if aid.shape is None or dtype.subdtype is not None:
                return h5py.AttributeManager(SimpleNamespace(id=oid))[name]
            known = (tid, dtype, h5py.h5t.py_create(dtype), h5py.h5t.check_string_dtype(dtype))
            self._types[name] = known
        _, dtype, htype, string = known
        arr = np.empty(aid.shape, dtype=dtype)
        aid.read(arr, mtype=htype)
        if string is not None and string.length is None:  # variable-length: bytes -> str, as h5py does
            if arr.ndim == 0:
                return bytes(arr[()]).decode("utf-8", "surrogateescape")
            arr = np.array([bytes(b).decode("utf-8", "surrogateescape") for b in arr.flat], dtype=dtype).reshape(arr.shape)
        return arr[()] if arr.ndim == 0 else arr

    def all(self, oid: Any, skip: frozenset[str] = frozenset()) -> dict[str, Any]:
        """Every attribute of ``oid`` but ``skip``, by name."""
        out: dict[str, Any] = {}
        for raw in names(oid):
            name = raw.decode("utf-8", "surrogateescape")
            if name not in skip:
                out[name] = self._value(oid, h5py.h5a.open(oid, name=raw), name)
        return out


def names(oid: Any) -> list[bytes]:
    """The attribute names of ``oid`` in one iteration (opening each by index costs more: a
    group with many attributes keeps them in a B-tree)."""
    out: list[bytes] = []
    h5py.h5a.iterate(oid, lambda name, *_: out.append(name))
    return out


def _encode(name: str | bytes) -> bytes:
    return name if isinstance(name, bytes) else name.encode("utf-8", "surrogateescape")


class AttributeView:
    """A read-only ``obj.attrs`` (``keys()``, ``in``, ``[name]``, ``get``) of object identifier
    ``oid`` whose reads go through :class:`AttributeReads`; names as h5py gives them (text, or
    the bytes when they are not UTF-8)."""

    def __init__(self, oid: Any, reads: AttributeReads) -> None:
        self._oid, self._reads = oid, reads

    def keys(self) -> list[str | bytes]:
        out: list[str | bytes] = []
        for raw in names(self._oid):
            try:
                out.append(raw.decode("utf-8"))
            except UnicodeDecodeError:
                out.append(raw)
        return out

    def __contains__(self, name: object) -> bool:
        return isinstance(name, (str, bytes)) and bool(h5py.h5a.exists(self._oid, _encode(name)))

    def __getitem__(self, name: str) -> Any:
        return self._reads.named(self._oid, name)

    def get(self, name: str, default: Any = None) -> Any:
        return self[name] if name in self else default
