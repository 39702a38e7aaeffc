"""robomimic filter keys: ``/mask/<name>``, a 1-D array of fixed-length byte strings.

robomimic's trainer selects demos with ``config.train.hdf5_filter_key``; its own tools write
``np.array(names, dtype="S")`` (``|S<n>``), which is what :func:`write_mask` writes. Filter keys
may overlap. Reading accepts variable-length strings too.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import h5py
import numpy as np

from dq_datasets.hdf5.layout import COMPLETE_ATTR, DQ_FORMAT_ATTR, demo_index, open_h5
from dq_datasets.schema import MalformedDatasetError

__all__ = ["MASK_GROUP", "filter_keys", "read_mask", "write_mask", "add_mask"]

MASK_GROUP = "mask"


def filter_keys(f: h5py.File) -> list[str]:
    """Names under ``/mask`` (sorted); empty when the file has no filter keys."""
    grp = f.get(MASK_GROUP)
    return sorted(k for k in grp.keys() if not k.startswith(".")) if isinstance(grp, h5py.Group) else []


def read_mask(f: h5py.File, name: str, *, check: bool = True) -> list[str]:
    """The demo names of filter key ``name``, in stored order.

    Raises ``KeyError`` for an unknown key and :class:`MalformedDatasetError` for a mask that is
    not a 1-D string array or (``check``) names a demo that is not in ``/data``.
    """
    path = f.filename
    grp = f.get(MASK_GROUP)
    if not isinstance(grp, h5py.Group) or name not in grp:
        raise KeyError(f"{path}: no filter key {name!r}; filter keys: {filter_keys(f)}")
    ds = grp[name]
    field = f"mask/{name}"
    if not isinstance(ds, h5py.Dataset) or ds.ndim != 1 or ds.dtype.kind not in "SOU":
        raise MalformedDatasetError(path, "a filter key must be a 1-D array of byte strings", field=field)
    names = [v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in ds[()].tolist()]
    if check:
        data = f.get("data")
        missing = [n for n in names if not isinstance(data, h5py.Group) or n not in data]
        if missing:
            raise MalformedDatasetError(path, f"filter key names demos missing from /data: {missing[:10]}", field=field)
    return names


def _check_name(name: str) -> None:
    if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
        raise ValueError(f"filter key name {name!r} must be a non-empty string without '/' (e.g. 'train')")


def write_mask(f: h5py.File, name: str, demo_names: Iterable[str], *, overwrite: bool = False) -> None:
    """Write filter key ``/mask/<name>`` as ``np.array(demo_names, dtype="S")``.

    Refuses (``FileExistsError``) to replace an existing key unless ``overwrite``. Every name must
    be a finished demo of ``/data`` and appear once; otherwise ``ValueError`` lists the bad names
    and nothing is written. An empty selection is allowed.
    """
    _check_name(name)
    names = [str(n) for n in demo_names]
    data = f.get("data")
    if not isinstance(data, h5py.Group):
        raise MalformedDatasetError(f.filename, "no /data group", field="data")
    tracked = DQ_FORMAT_ATTR in data.attrs
    bad = [
        n
        for n in names
        if demo_index(n) is None
        or n not in data
        or (tracked and COMPLETE_ATTR not in data[n].attrs)
    ]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if bad or dupes:
        parts = []
        if bad:
            parts.append(f"not (finished) demos of /data: {bad[:10]}")
        if dupes:
            parts.append(f"listed more than once: {dupes[:10]}")
        raise ValueError(f"{f.filename}: filter key {name!r} rejected, " + "; ".join(parts))
    grp = f.require_group(MASK_GROUP)
    if name in grp and not overwrite:
        raise FileExistsError(f"{f.filename}: filter key {name!r} exists; pass overwrite=True to replace it")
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


def add_mask(path: str | Path, name: str, demo_names: Iterable[str], *, overwrite: bool = False) -> None:
    """Open an existing file for writing, write one filter key (:func:`write_mask`), close it.

    The path-level entry point for views that materialise a selection as a filter key.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such dataset file")
    f = open_h5(p, "r+")
    try:
        write_mask(f, name, demo_names, overwrite=overwrite)
    finally:
        f.close()

