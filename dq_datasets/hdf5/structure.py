"""A demo group's structure, checked in one pass over its link table: :func:`demo_problems`.

What is checked is the reader's contract for a demo (see :class:`~dq_datasets.hdf5.reader.RobomimicReader`):
``actions`` is a 2-D dataset; every per-step array (the ``STEP_FIELDS``, ``obs/*``,
``next_obs/*``) is a dataset as long as ``actions``, with no zero-width dimension, and declares at most ``max_array_bytes``;
``@num_samples`` agrees; nothing points outside the file (external links, external raw storage,
virtual datasets) unless allowed. Each problem is a :class:`Problem` naming demo and field.

The check uses h5py's low-level identifiers (``h5o.open``, ``h5g._path_valid``, the link and
creation property calls) rather than ``Group``/``Dataset`` objects: it makes the same libhdf5 calls
that ``name in group``, ``group.get(name, getlink=True)``, ``group.get(name)``, ``ds.external`` and
``ds.is_virtual`` make, so a file gives the same verdicts, without the high-level objects' Python
cost (a file back-reference, a property-list cache and a registry entry for each object, several
times per dataset). Each object is opened once and closed when the check of its demo ends.
"""

from __future__ import annotations

import math
import os
import time
from collections import OrderedDict
from dataclasses import dataclass
from dataclasses import field as dc_field
from types import SimpleNamespace
from typing import Any, Literal, NamedTuple

import h5py
import numpy as np
import h5py.h5d as h5d
import h5py.h5g as h5g
import h5py.h5i as h5i
import h5py.h5l as h5l
import h5py.h5o as h5o

from dq_datasets.hdf5.attributes import AttributeReads
from dq_datasets.hdf5.layout import STEP_FIELDS, external_link, int_attr, link_name, link_resolves, stored_outside

__all__ = ["ArrayInfo", "DemoLayout", "Problem", "REFUSED", "FileChecks", "TypeCache", "demo_problems", "shared_checks", "kind_name"]

REFUSED = "; refused (pass allow_external=True)"


class Problem(NamedTuple):
    """One problem of a demo: ``field`` (``None`` for the demo as a whole), ``message`` and its
    ``kind``: ``"foreign"`` for data kept outside the file (a :class:`ForeignStorageError`),
    ``"length"`` for lengths that disagree (a :class:`LengthMismatchError`), ``"other"``."""

    demo: str | None
    field: str | None
    message: str
    kind: Literal["other", "foreign", "length"] = "other"

    @property
    def foreign(self) -> bool:
        return self.kind == "foreign"

    @property
    def length(self) -> bool:
        return self.kind == "length"


_KIND_NAMES = {h5i.GROUP: "Group", h5i.DATASET: "Dataset", h5i.DATATYPE: "Datatype"}


def _encode(name: str | bytes) -> bytes:
    return name if isinstance(name, bytes) else name.encode("utf-8")


def _open(parent: h5g.GroupID, name: bytes) -> Any:
    """``group.get(name)``: the object's identifier, or ``None`` where the link does not resolve."""
    try:
        return h5o.open(parent, name)
    except KeyError:
        return None


def kind_name(oid: Any) -> str:
    """The h5py class name of an object identifier (``type(group[name]).__name__``); h5py's
    ``TypeError`` for an object of no known kind, as ``group[name]`` raises."""
    kind = _KIND_NAMES.get(h5i.get_type(oid))
    if kind is None:
        raise TypeError("Unknown object type")
    return kind


def _resolves(parent: h5g.GroupID, name: bytes, kind: int | None) -> bool:
    """``name in group`` for an entry whose link type the link iteration gave (``None``: absent)."""
    if kind is None:
        return False
    return kind == h5l.TYPE_HARD or link_resolves(parent, name)


@dataclass(frozen=True)
class ArrayInfo:
    """A per-step dataset as the check saw it: ``shape``, ``dtype`` (h5py's), and ``offset``, the
    file offset of its raw bytes when they are stored contiguously in the file and are exactly
    ``dtype``'s bytes (a standard integer or float type); ``None`` otherwise (chunked, compact,
    not yet allocated, or a type libhdf5 must convert)."""

    shape: tuple[int, ...]
    dtype: np.dtype
    offset: int | None


@dataclass(frozen=True)
class DemoLayout:
    """A checked demo: ``length`` (of ``actions``), an :class:`ArrayInfo` per per-step dataset
    (``actions``, ``states``, ..., ``obs/<key>``, ``next_obs/<key>``), the ``entries`` directly in
    the demo group that resolve (``name in group``), and how many entries its ``obs`` /
    ``next_obs`` groups list (0 when absent)."""

    length: int
    arrays: dict[str, ArrayInfo]
    entries: frozenset[str]
    obs: int
    next_obs: int


class TypeCache:
    """numpy dtypes of HDF5 types by field name: h5py's type conversion costs more than opening
    the dataset, and a file's demos share their fields' types (compared with ``H5Tequal``)."""

    def __init__(self) -> None:
        self._known: dict[str, tuple[h5py.h5t.TypeID, np.dtype, bool]] = {}

    def dtype(self, field: str, ds: h5d.DatasetID) -> tuple[np.dtype, bool]:
        """``ds``'s numpy dtype, and whether its stored bytes are that dtype's bytes (an integer
        or float type equal to numpy's own: no conversion when read)."""
        tid = ds.get_type()
        known = self._known.get(field)
        if known is not None and tid == known[0]:
            return known[1], known[2]
        dtype = tid.dtype
        raw = dtype.kind in "iuf" and tid == h5py.h5t.py_create(dtype)
        self._known[field] = (tid, dtype, raw)
        return dtype, raw


@dataclass
class FileChecks:
    """What readers of one file version share in a process: demo ``verdicts`` (the reader's
    check results), the dtype cache of its fields, the attribute type cache and decoded demo
    ``metadata``."""

    verdicts: dict[str, Any] = dc_field(default_factory=dict)
    types: TypeCache = dc_field(default_factory=TypeCache)
    attributes: AttributeReads = dc_field(default_factory=AttributeReads)
    metadata: dict[str, dict[str, Any]] = dc_field(default_factory=dict)


_SHARED: OrderedDict[tuple[Any, ...], FileChecks] = OrderedDict()
_SHARED_MAX = 16
_SETTLED_S = 2.0


def shared_checks(f: h5py.File, *policy: Any) -> FileChecks:
    """The :class:`FileChecks` that readers of this file version with the same ``policy`` (the
    reader's refusal settings) share: a demo is checked once per process however many readers
    open the file. The version is the open file's own identity and timestamps (``fstat``:
    device, inode, size, modification and change times in nanoseconds), so a file written since
    gets new checks. File timestamps advance in coarse ticks (milliseconds), so two writes in one
    tick can leave the same version: a file changed within the last ``_SETTLED_S`` seconds, or
    not on the plain POSIX driver, gets checks of its own reader only."""
    try:
        if f.driver != "sec2":
            raise OSError("not a plain file descriptor")
        st = os.fstat(f.id.get_vfd_handle())
    except (OSError, ValueError, TypeError, RuntimeError):
        return FileChecks()
    if time.time() - max(st.st_mtime, st.st_ctime) < _SETTLED_S:
        return FileChecks()
    key = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns, *policy)
    if key in _SHARED:
        _SHARED.move_to_end(key)
        return _SHARED[key]
    _SHARED[key] = shared = FileChecks()
    while len(_SHARED) > _SHARED_MAX:
        _SHARED.popitem(last=False)
    return shared


def _links(gid: h5g.GroupID) -> dict[bytes, int]:
    """Every entry of a group and its link type (hard, soft, external), in one iteration."""
    out: dict[bytes, int] = {}

    def note(name: bytes, info: Any) -> None:
        out[name] = info.type

    gid.links.iterate(note, info=True)
    return out


class _Demo:
    """The pieces of one check: the demo, the refusal policy, what was opened, the problems."""

    def __init__(self, demo: str, allow_external: bool) -> None:
        self.demo = demo
        self.allow_external = allow_external
        self.problems: list[Problem] = []
        self.opened: list[Any] = []
        self.offsets: dict[str, int | None] = {}

    def entry(self, parent: h5g.GroupID, name: bytes, kind: int, field: str) -> Any:
        """Open entry ``name`` (``None`` if it does not resolve), noting foreign storage."""
        why = None
        if not self.allow_external and kind == h5l.TYPE_EXTERNAL:
            why = external_link(parent, name)
        oid: Any = _open(parent, name)
        if oid is not None:
            self.opened.append(oid)
        if isinstance(oid, h5d.DatasetID):
            # A defined offset means contiguous storage inside this file: libhdf5 gives none for
            # external raw storage, virtual, chunked or compact datasets (their property list says which).
            offset = self.offsets[field] = _offset(oid)
            if why is None and offset is None and not self.allow_external:
                why = stored_outside(oid)
        if why is not None:
            self.problems.append(Problem(self.demo, field, why + REFUSED, "foreign"))
        return oid

    def close(self) -> None:
        """Close what the check opened now (cheaper than leaving it to garbage collection)."""
        for oid in self.opened:
            if oid.valid:
                oid.close()


def _offset(ds: Any) -> int | None:
    return ds.get_offset()


def _shape(ds: Any) -> tuple[int, ...] | None:
    if not isinstance(ds, h5d.DatasetID):
        return None
    space = ds.get_space()
    try:
        return space.shape
    finally:
        space.close()


def demo_problems(
    data: h5g.GroupID, demo: str, *, allow_external: bool, max_array_bytes: int, path: str, types: TypeCache | None = None
) -> tuple[int | None, list[Problem], DemoLayout | None]:
    """Check demo group ``demo`` of ``/data`` (``data``); return (length of ``actions`` or
    ``None``, problems, the demo's :class:`DemoLayout` when there are none). libhdf5's own
    errors on a corrupt file propagate (the caller's :func:`~dq_datasets.hdf5.layout.guard_h5`
    names them)."""
    grp = h5o.open(data, _encode(demo))
    if not isinstance(grp, h5g.GroupID):
        return None, [Problem(demo, None, f"must be a group, found {kind_name(grp)}")], None
    check = _Demo(demo, allow_external)
    try:
        return _check(grp, check, max_array_bytes, path, types if types is not None else TypeCache())
    finally:
        check.close()


def _check(grp: h5g.GroupID, check: _Demo, max_array_bytes: int, path: str,
           types: TypeCache) -> tuple[int | None, list[Problem], DemoLayout | None]:
    demo = check.demo
    links = _links(grp)
    kind = links.get(b"actions")
    acts = check.entry(grp, b"actions", kind, "actions") if kind is not None and _resolves(grp, b"actions", kind) else None
    if check.problems:
        return None, check.problems, None
    if not isinstance(acts, h5d.DatasetID):
        return None, [Problem(demo, "actions", "missing (every robomimic demo needs actions)")], None
    shape = _shape(acts)
    assert shape is not None
    if len(shape) != 2:
        return None, [Problem(demo, "actions", f"shape {shape}, expected 2-D (T, A)")], None
    n = int(shape[0])
    fields: list[tuple[str, Any]] = [("actions", acts)]
    for f in STEP_FIELDS[1:]:
        fb, kind = f.encode(), links.get(f.encode())
        if kind is not None and _resolves(grp, fb, kind):
            fields.append((f, check.entry(grp, fb, kind, f)))
    counts: dict[str, int] = {}
    for sub in ("obs", "next_obs"):
        sb, kind = sub.encode(), links.get(sub.encode())
        if kind is None or not _resolves(grp, sb, kind):
            continue
        g = check.entry(grp, sb, kind, sub)
        if not isinstance(g, h5g.GroupID):
            check.problems.append(Problem(demo, sub, "must be a group of per-key datasets"))
            continue
        keys = _links(g)
        counts[sub] = len(keys)
        for kb, kkind in keys.items():
            field = f"{sub}/{link_name(kb)!s}"
            oid = check.entry(g, kb, kkind, field)
            if oid is None:  # listed but does not resolve: ``group[k]`` raises, as h5py does
                oid = h5o.open(g, kb)
            fields.append((field, oid))
    if check.problems:
        return n, check.problems, None
    space = {name: shape if name == "actions" else _shape(ds) for name, ds in fields}
    problems: list[Problem] = []
    dtypes: dict[str, tuple[np.dtype, bool]] = {}
    for name, ds in fields:
        if isinstance(ds, h5d.DatasetID):
            dtypes[name] = types.dtype(name, ds)
            dtype = dtypes[name][0]
            nbytes = math.prod(space[name] or ()) * dtype.itemsize
            if nbytes > max_array_bytes:
                problems.append(Problem(demo, name, f"declares {space[name]} {dtype}, over the {max_array_bytes}-byte limit"))
    if problems:
        return n, problems, None
    for name, dims in space.items():
        if dims is not None and len(dims) > 1 and 0 in dims[1:]:
            problems.append(Problem(demo, name, f"shape {dims}: a per-step array must hold values at each step (zero width)"))
            continue
        if name == "actions":
            continue
        if dims is None or len(dims) < 1:
            problems.append(Problem(demo, name, "must be a per-step dataset (T, ...)"))
        elif dims[0] != n:
            problems.append(Problem(demo, name, f"length {dims[0]} != {n} (length of actions)", "length"))
    if h5py.h5a.exists(grp, b"num_samples"):
        declared = int_attr(h5py.AttributeManager(SimpleNamespace(id=grp))["num_samples"], path, demo, "@num_samples")
        if declared != n:
            problems.append(Problem(demo, "@num_samples", f"{declared} != {n} (length of actions)", "length"))
    if problems:
        return n, problems, None
    arrays = {name: ArrayInfo(space[name] or (), dtypes[name][0], check.offsets[name] if dtypes[name][1] else None)
              for name, _ in fields}
    entries = frozenset(name.decode("utf-8", "surrogateescape") for name, kind in links.items() if _resolves(grp, name, kind))
    return n, problems, DemoLayout(n, arrays, entries, counts.get("obs", 0), counts.get("next_obs", 0))
