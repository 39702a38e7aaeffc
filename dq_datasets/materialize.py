"""Writing a view out: as a robomimic filter key in its source, or as a new robomimic file.

Sources are never modified except by :func:`write_filter_key`, which adds one ``mask/`` key
(written under a temporary name, flushed, then swapped in). :func:`write_hdf5` builds the new
file under a temporary name beside the target and renames it into place, so an interruption
leaves no half file at the target.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dq_datasets.hdf5 import RobomimicReader, add_mask
from dq_datasets.hdf5.layout import COMPLETE_ATTR, DQ_FORMAT, DQ_FORMAT_ATTR, open_h5
from dq_datasets.hdf5.masks import write_mask
from dq_datasets.schema import DatasetError, InvalidArgument, OutputExistsError

if TYPE_CHECKING:
    from dq_datasets.views import DatasetView

__all__ = ["write_filter_key", "write_hdf5"]


def write_filter_key(view: DatasetView, name: str, *, overwrite: bool = False) -> None:
    """Add filter key ``name`` listing the view's demos to its source file.

    Touches nothing else in the file. Refuses (``FileExistsError``) to replace an existing key
    unless ``overwrite``; refuses a view over several files (write one key per source, or
    :meth:`DatasetView.to_hdf5` a merged file).
    """
    if len(view.sources) != 1:
        raise InvalidArgument(
            f"to_mask needs a view over one file, this one spans {len(view.sources)}: "
            "use to_hdf5() to merge them first"
        )
    add_mask(view.sources[0], name, [r.demo for r in view.refs], overwrite=overwrite)


def write_hdf5(view: DatasetView, path: Path, *, overwrite: bool = False) -> Path:
    """Copy the view's episodes (renumbered ``demo_0``...) into a new robomimic file at ``path``.

    Every array and attribute of a demo is copied bit for bit (h5py group copy keeps dtypes,
    chunking and attributes). Filter keys of
    the sources are kept, restricted to the selected episodes and renamed; keys of the same name
    in several sources are merged. All sources must share ``env_args``.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path} exists; pass overwrite=True to replace it")
    if any(path.resolve() == s for s in view.sources):
        raise InvalidArgument(f"{path} is a source of this view; write to another file")
    env_args = _common_env_args(view)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        _write(view, tmp, env_args)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _common_env_args(view: DatasetView) -> dict | None:
    args = []
    for p in view.sources:
        with RobomimicReader(p) as r:
            args.append(r.env_args)
    if any(a != args[0] for a in args[1:]):
        raise InvalidArgument(f"sources have different env_args; cannot merge {[str(p) for p in view.sources]}")
    return args[0]


def _write(view: DatasetView, tmp: Path, env_args: dict | None) -> None:
    new_names: dict[tuple[int, str], str] = {}
    total = 0
    masks: dict[str, list[str]] = {}
    with open_h5(tmp, "w") as out:
        data = out.create_group("data")
        for i, src_path in enumerate(view.sources):
            refs = [r for r in view.refs if r.source == i]
            if not refs:
                continue
            with open_h5(src_path, "r") as src:
                for r in refs:
                    new = f"demo_{len(new_names)}"
                    new_names[(i, r.demo)] = new
                    src.copy(src["data"][r.demo], data, name=new)
                    data[new].attrs[COMPLETE_ATTR] = True
                    total += int(data[new]["actions"].shape[0])
                for key in src["mask"].keys() if "mask" in src else []:
                    if key.startswith("."):
                        continue
                    members = {n.decode() if isinstance(n, bytes) else str(n) for n in src["mask"][key][()]}
                    masks.setdefault(key, []).extend(
                        new_names[(i, r.demo)] for r in refs if r.demo in members
                    )
        # Keep robomimic's order of keys within the file: names in new (view) order.
        order = {n: k for k, n in enumerate(new_names.values())}
        data.attrs["total"] = np.int64(total)
        if env_args is not None:
            data.attrs["env_args"] = json.dumps(env_args, indent=4)
        data.attrs[DQ_FORMAT_ATTR] = DQ_FORMAT
        for key, names in masks.items():
            write_mask(out, key, sorted(names, key=order.__getitem__), overwrite=True)
        out.flush()
    # Re-open once read-only: a file we cannot read back must not replace anything.
    with RobomimicReader(tmp) as check:
        if len(check.demos()) != len(new_names):
            raise DatasetError(f"{tmp}: wrote {len(new_names)} demos, read back {len(check.demos())}")
