"""robomimic filter keys: ``/mask/<name>``, a 1-D array of fixed-length byte strings.

robomimic's trainer selects demos with ``config.train.hdf5_filter_key``; its own tools write
``np.array(names, dtype="S")`` (``|S<n>``), which is what :func:`write_mask` writes. Filter keys
may overlap. Reading accepts variable-length strings too. These functions work on an open
``h5py.File``; writing keys into a file on disk, safely, is :mod:`dq_datasets.hdf5.mask_files`.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

import h5py
import numpy as np

from dq_datasets.hdf5.layout import COMPLETE_ATTR, DQ_FORMAT_ATTR, demo_index, guard_h5, text_value
from dq_datasets.schema import (
    FilterKeyExistsError,
    FilterKeyNotFoundError,
    InvalidArgument,
    MalformedDatasetError,
    filter_key_name_problem,
)

__all__ = ["MASK_GROUP", "filter_keys", "read_mask", "write_mask", "check_mask"]

MASK_GROUP = "mask"


def filter_keys(f: h5py.File) -> list[str]:
    """Names under ``/mask`` (sorted); empty when the file has no filter keys."""
    with guard_h5(f.filename, field=MASK_GROUP):
        grp = f.get(MASK_GROUP)
        return sorted(k for k in grp.keys() if not k.startswith(".")) if isinstance(grp, h5py.Group) else []


def read_mask(f: h5py.File, name: str, *, check: bool = True) -> list[str]:
    """The demo names of filter key ``name``, in stored order.

    Raises :class:`FilterKeyNotFoundError` (a ``KeyError``) for an unknown key and
    :class:`MalformedDatasetError` for a mask that is not a 1-D string array, is not UTF-8, or
    (``check``) names a demo that is not in ``/data``.
    """
    path = f.filename
    field = f"mask/{name}"
    with guard_h5(path, field=field):
        return _read_mask(f, name, path, field, check)


def _read_mask(f: h5py.File, name: str, path: str, field: str, check: bool) -> list[str]:
    grp = f.get(MASK_GROUP)
    if not isinstance(grp, h5py.Group) or name not in grp:
        raise FilterKeyNotFoundError(f"{path}: no filter key {name!r}; filter keys: {filter_keys(f)}")
    ds = grp.get(name)
    if not isinstance(ds, h5py.Dataset) or ds.ndim != 1 or ds.dtype.kind not in "SOU":
        raise MalformedDatasetError(path, "a filter key must be a 1-D array of byte strings", field=field)
    if ds.external or ds.is_virtual:
        raise MalformedDatasetError(path, "a filter key must be stored in the file itself", field=field)
    names = [text_value(v, path, None, field) for v in ds[()].tolist()]
    if check:
        dupes = sorted(n for n, c in Counter(names).items() if c > 1)
        if dupes:
            raise MalformedDatasetError(path, f"filter key lists demos more than once: {dupes[:10]}", field=field)
        data = f.get("data")
        missing = [n for n in names if not isinstance(data, h5py.Group) or n not in data]
        if missing:
            raise MalformedDatasetError(path, f"filter key names demos missing from /data: {missing[:10]}", field=field)
    return names


def _check_name(name: str) -> None:
    problem = filter_key_name_problem(name)
    if problem is not None:
        raise InvalidArgument(problem)


def write_mask(f: h5py.File, name: str, demo_names: Iterable[str], *, overwrite: bool = False) -> None:
    """Write filter key ``/mask/<name>`` as ``np.array(demo_names, dtype="S")``.

    Refuses (:class:`~dq_datasets.schema.FilterKeyExistsError`, a ``FileExistsError``) to replace an existing key
    unless ``overwrite``. Every name must be a finished demo of ``/data`` and appear once;
    otherwise :class:`~dq_errors.InvalidArgument` (a ``ValueError``) lists the bad names and
    nothing is written. An empty selection is allowed.
    """
    names = check_mask(f, name, demo_names, overwrite=overwrite)
    grp = f.require_group(MASK_GROUP)
    # Write under a temporary name and flush first, then swap it in: an interruption leaves the
    # old key (or none) and a stray ".tmp" key, never a half-written filter key under `name`.
    tmp = f".{name}.tmp"
    if tmp in grp:
        del grp[tmp]
    grp.create_dataset(tmp, data=np.array(names, dtype="S") if names else np.zeros((0,), dtype="S1"))
    f.flush()
    if name in grp:
        del grp[name]
    grp.move(tmp, name)
    f.flush()


def check_mask(f: h5py.File, name: str, demo_names: Iterable[str], *, overwrite: bool = False) -> list[str]:
    """Every check :func:`write_mask` makes, without writing (works on a read-only file).

    Returns the names as strings; raises what :func:`write_mask` would.
    """
    _check_name(name)
    names = [str(n) for n in demo_names]
    with guard_h5(f.filename, field="data"):
        data = f.get("data")
        if not isinstance(data, h5py.Group):
            raise MalformedDatasetError(f.filename, "no /data group", field="data")
        tracked = DQ_FORMAT_ATTR in data.attrs
        bad = [
            n
            for n in names
            if demo_index(n) is None
            or n not in data
            or not isinstance(data.get(n, getlink=True), h5py.HardLink)
            or (tracked and COMPLETE_ATTR not in data[n].attrs)
        ]
        grp = f.get(MASK_GROUP)
        exists = isinstance(grp, h5py.Group) and name in grp
        if grp is not None and not isinstance(grp, h5py.Group):
            raise MalformedDatasetError(f.filename, "must be a group of filter keys", field=MASK_GROUP)
    dupes = sorted(n for n, c in Counter(names).items() if c > 1)
    if bad or dupes:
        parts = []
        if bad:
            parts.append(f"not (finished) demos of /data: {bad[:10]}")
        if dupes:
            parts.append(f"listed more than once: {dupes[:10]}")
        raise InvalidArgument(f"{f.filename}: filter key {name!r} rejected, " + "; ".join(parts))
    if exists and not overwrite:
        raise FilterKeyExistsError(f"{f.filename}: filter key {name!r} exists; pass overwrite=True to replace it")
    return names
