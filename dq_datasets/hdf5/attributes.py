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

__all__ = ["AttributeReads"]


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
        tid, known = aid.get_type(), self._types.get(name)
        if known is None or not tid == known[0]:
            dtype = aid.dtype
            if aid.shape is None or dtype.subdtype is not None:
                return name, h5py.AttributeManager(SimpleNamespace(id=oid))[name]
            known = (tid, dtype, h5py.h5t.py_create(dtype), h5py.h5t.check_string_dtype(dtype))
            self._types[name] = known
        _, dtype, htype, string = known
        arr = np.empty(aid.shape, dtype=dtype)
        aid.read(arr, mtype=htype)
        if string is not None and string.length is None:  # variable-length: bytes -> str, as h5py does
            arr = np.array([bytes(b).decode("utf-8", "surrogateescape") for b in arr.flat], dtype=dtype).reshape(arr.shape)
        return name, arr[()] if arr.ndim == 0 else arr

    def all(self, oid: Any, skip: frozenset[str] = frozenset()) -> dict[str, Any]:
        """Every attribute of ``oid`` but ``skip``, by name."""
        out: dict[str, Any] = {}
        for i in range(self.count(oid)):
            got = self.read(oid, i, skip)
            if got is not None:
                out[got[0]] = got[1]
        return out
