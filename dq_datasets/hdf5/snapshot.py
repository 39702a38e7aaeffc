"""An exact snapshot of an HDF5 file, to compare two files (tests, benchmarks): :func:`h5_snapshot`.

Re-exported by :mod:`dq_datasets.lerobot.testing` (round-trip checks).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np

__all__ = ["h5_snapshot", "snapshot_diff"]


def _value(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return ("array", v.dtype.str, v.shape, v.tobytes())
    if isinstance(v, np.generic):
        return ("scalar", v.dtype.str, v.tobytes())
    return (type(v).__name__, v)


def h5_snapshot(path: str | Path) -> dict[str, tuple[Any, ...]]:
    """Every group and dataset of an HDF5 file: kind, dtype, shape, raw bytes and attributes (exact)."""
    out: dict[str, tuple[Any, ...]] = {}
    with h5py.File(path, "r") as f:
        def visit(name: str, obj: Any) -> None:
            attrs = tuple(sorted((k, _value(obj.attrs[k])) for k in obj.attrs))
            if isinstance(obj, h5py.Dataset):
                out[name] = ("dataset", obj.dtype.str, obj.shape, obj[()].tobytes(), attrs)
            else:
                out[name] = ("group", attrs)
        visit("/", f)
        f.visititems(visit)
    return out


def snapshot_diff(a: dict[str, tuple[Any, ...]], b: dict[str, tuple[Any, ...]]) -> list[str]:
    """Names whose content differs between two :func:`h5_snapshot` results (empty: identical)."""
    diffs = [f"only in first: {k}" for k in sorted(set(a) - set(b))] + [f"only in second: {k}" for k in sorted(set(b) - set(a))]
    for k in sorted(set(a) & set(b)):
        if a[k] != b[k]:
            parts = [i for i, (x, y) in enumerate(zip(a[k], b[k])) if x != y]
            diffs.append(f"{k}: differs in {['kind', 'dtype', 'shape', 'data', 'attrs'][parts[0]] if a[k][0] == 'dataset' else 'attrs'}")
    return diffs
