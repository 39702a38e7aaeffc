"""Whole-demo reads for bulk consumers (the LeRobot export): :class:`DemoReads`.

Construction does, for the whole selection, what the reader does lazily, before any array is
read: every demo is checked (:meth:`RobomimicReader.check`: per-step lengths, declared sizes under
``max_array_bytes``, no external links / external storage / virtual datasets unless the reader
allows them) while a watchdog child reads every demo's attributes within a time limit
(:func:`~dq_datasets.hdf5.watchdog.start_probe`: corrupt attribute storage can make libhdf5
spin). Arrays are then read as their check recorded them (:meth:`RobomimicReader.read_checked`:
contiguous ones straight from their file offset, nothing opened again), attributes with their
types converted once per name. Reads are limited to the selection and to the per-step datasets
that check covered.

>>> import tempfile, os
>>> from dq_datasets.hdf5 import RobomimicReader
>>> from dq_datasets.lerobot.testing import synth_square
>>> with tempfile.TemporaryDirectory() as d:
...     _ = synth_square(os.path.join(d, "s.hdf5"), demos=2, steps=5)
...     with RobomimicReader(os.path.join(d, "s.hdf5")) as r, DemoReads(r, r.demos()) as reads:
...         m = reads.members("demo_1")
...         a = reads.arrays("demo_1", ["actions", "obs/object"])
>>> "states" in m.names, m.obs, {k: v.shape for k, v in a.items()}
(True, 10, {'actions': (5, 7), 'obs/object': (5, 14)})
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import h5py
import numpy as np

from dq_datasets.hdf5.attributes import AttributeReads
from dq_datasets.hdf5.layout import ClosingContext, guard_h5
from dq_datasets.hdf5.reader import RobomimicReader
from dq_datasets.hdf5.watchdog import probe_data_attributes, start_probe
from dq_datasets.schema import DemoNotFoundError, MalformedDatasetError, MissingFieldError

__all__ = ["DemoMembers", "DemoReads"]


@dataclass(frozen=True)
class DemoMembers:
    """What a demo group holds, from its link table only (nothing read).

    ``names``: the entries directly in the group that resolve (``actions``, ``obs``, ``states``, ...);
    ``obs`` / ``next_obs``: how many entries those subgroups hold (0 when absent).
    """

    names: frozenset[str]
    obs: int
    next_obs: int


class DemoReads(ClosingContext):
    """Fast whole-array reads of the demos ``demos`` of ``reader`` (see the module docstring).

    Use as a context manager or ``close()`` it; the reader must stay open meanwhile. Every error names the file and the demo: a corrupt file raises
    :class:`MalformedDatasetError`, a missing dataset :class:`MissingFieldError`, a demo outside
    the selection :class:`DemoNotFoundError`.
    """

    def __init__(self, reader: RobomimicReader, demos: Sequence[str]) -> None:
        self.reader = reader
        self.path = str(reader.path)
        selected = list(demos)
        # A child reads every demo's attributes within a time limit and sends them back, while this
        # process checks every demo (structure, sizes, external links/storage) before any raw read.
        with start_probe(reader.path, selected, deep=False, keep=True) as probe:
            for demo in selected:
                reader.check(demo)
        self._attr_values = probe.values
        self._selected = frozenset(selected)
        with guard_h5(self.path, field="data"):
            self._data = reader._f["data"].id
        self._types: dict[str, tuple[h5py.h5t.TypeID, np.dtype, bytes]] = {}
        self._attrs = AttributeReads()
        self._last: tuple[str, h5py.h5g.GroupID] | None = None

    def close(self) -> None:
        """Forget the open demo group; safe to call more than once."""
        self._last = None

    def _gid(self, demo: str) -> h5py.h5g.GroupID:
        if demo not in self._selected:
            raise DemoNotFoundError(f"{self.path}: demo {demo!r} is not among the {len(self._selected)} selected for reading")
        last = self._last
        if last is not None and last[0] == demo:
            return last[1]
        gid = h5py.h5g.open(self._data, demo.encode())
        self._last = (demo, gid)
        return gid

    def members(self, demo: str) -> DemoMembers:
        """The entries of ``demo`` and the sizes of its ``obs``/``next_obs`` groups (from its check)."""
        if demo not in self._selected:
            self._gid(demo)  # refuses it
        layout = self.reader.layout(demo)
        return DemoMembers(layout.entries, layout.obs, layout.next_obs)

    def arrays(self, demo: str, fields: Iterable[str]) -> dict[str, np.ndarray]:
        """Read the datasets ``fields`` of ``demo`` whole (``actions``, ``obs/<key>``, ...), as
        ``RobomimicReader.array`` returns them (same dtype, shape and bytes)."""
        fields = list(fields)
        out: dict[str, np.ndarray] = {}
        with guard_h5(self.path, demo):
            if demo not in self._selected:
                self._gid(demo)  # refuses it
            arrays = self.reader.layout(demo).arrays  # checked at construction: shapes, dtypes, offsets
            rest = []
            for field in fields:
                info = arrays.get(field)
                if info is None or info.dtype.kind not in "biufc":
                    rest.append(field)
                else:
                    out[field] = self.reader.read_checked(demo, field, info)
            gid = self._gid(demo) if rest else None
            groups: dict[str, h5py.h5g.GroupID] = {}
            for field in rest:
                assert gid is not None
                sub, _, name = field.rpartition("/")
                parent = gid
                if sub:
                    if sub not in groups:
                        groups[sub] = self._open_group(gid, sub, demo)
                    parent = groups[sub]
                out[field] = self._read(parent, field, name, demo)
        return {f: out[f] for f in fields}

    def _open_group(self, gid: h5py.h5g.GroupID, sub: str, demo: str) -> h5py.h5g.GroupID:
        if sub not in ("obs", "next_obs"):  # the check covered only these subgroups
            raise MalformedDatasetError(self.path, "bulk reads cover actions, the per-step fields, obs/ and next_obs/", demo, sub)
        try:
            return h5py.h5g.open(gid, sub.encode())
        except KeyError:
            raise MissingFieldError(self.path, demo, sub, "not in this demo") from None

    def _read(self, gid: h5py.h5g.GroupID, key: str, name: str, demo: str) -> np.ndarray:
        known = self._types.get(key)
        try:
            ds = h5py.h5d.open(gid, known[2] if known is not None else name.encode())
        except KeyError:
            raise MissingFieldError(self.path, demo, key, "not in this demo") from None
        if known is not None and ds.get_type() == known[0]:
            dtype = known[1]
        else:
            dtype = ds.dtype
            if known is None:
                self._types[key] = (ds.get_type(), dtype, name.encode())
        shape = ds.get_space().shape
        nbytes = float(np.prod(shape, dtype=np.float64)) * dtype.itemsize
        if nbytes > self.reader.max_array_bytes:  # the check bounds the fields it knows; this bounds every read
            raise MalformedDatasetError(self.path, f"declares {shape} {dtype}, over the {self.reader.max_array_bytes}-byte limit",
                                        demo, key)
        out = np.empty(shape, dtype=dtype)
        if out.size:
            ds.read(h5py.h5s.ALL, h5py.h5s.ALL, out)
        return out

    def attrs(self, demo: str, skip: frozenset[str] = frozenset()) -> dict[str, Any]:
        """Every attribute of ``demo`` but ``skip``, as h5py's ``attrs[name]`` returns it: as the
        watchdog child read them, else read now (:class:`~dq_datasets.hdf5.attributes.AttributeReads`)."""
        known = self._attr_values.get(demo)
        if known is not None and demo in self._selected:
            return {k: v for k, v in known.items() if k not in skip}
        with guard_h5(self.path, demo):
            return self._attrs.all(self._gid(demo), skip)

    def data_attrs(self) -> dict[str, Any]:
        """Every ``/data`` attribute as h5py returns it (strings undecoded; the reader's
        :attr:`~RobomimicReader.data_attrs` decodes them)."""
        probe_data_attributes(self.reader.path)
        with guard_h5(self.path, field="data"):
            attrs = self.reader._f["data"].attrs
            return {k: attrs[k] for k in attrs.keys()}
