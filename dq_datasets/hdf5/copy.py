"""Copy demos of robomimic files into a new file bit for bit (what ``DatasetView.to_hdf5`` writes).

Each source is first checked read-only through :class:`RobomimicReader` (every copied demo's
structure, no external links or external/virtual storage, its filter keys), so a copy never
follows a file's pointers to other files.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dq_datasets.hdf5.layout import COMPLETE_ATTR, DQ_FORMAT, DQ_FORMAT_ATTR, as_dataset, as_group, guard_h5, open_h5
from dq_datasets.hdf5.masks import write_mask
from dq_datasets.hdf5.reader import RobomimicReader
from dq_datasets.hdf5.watchdog import probe_attributes
from dq_datasets.schema import DatasetError

__all__ = ["copy_demos"]


def copy_demos(target: Path, selections: Sequence[tuple[Path, Sequence[str]]], env_args: dict[str, Any] | None) -> int:
    """Write a new robomimic file at ``target`` with the demos of each ``(source, demos)`` in turn,
    renumbered ``demo_0``..., and every filter key restricted to them (keys of the same name in
    several sources merged). Returns the number of demos written; ``target`` is read back once.
    """
    masks_of: list[dict[str, set[str]]] = []
    for src, demos in selections:  # read-only checks before anything is copied
        probe_attributes(src, demos)  # the group copy reads every attribute: bound it first
        with RobomimicReader(src) as r:
            for d in demos:
                r.check(d)
            masks_of.append({k: set(r.mask(k)) for k in r.filter_keys()} if demos else {})
    new_names: dict[tuple[int, str], str] = {}
    total = 0
    masks: dict[str, list[str]] = {}
    with open_h5(target, "w") as out:
        data = out.create_group("data")
        for i, (src_path, demos) in enumerate(selections):
            if not demos:
                continue
            with open_h5(src_path, "r") as src, guard_h5(src_path):
                for d in demos:
                    new = f"demo_{len(new_names)}"
                    new_names[(i, d)] = new
                    src.copy(as_group(src["data"], src_path)[d], data, name=new)
                    copied = as_group(data[new], target, new)
                    copied.attrs[COMPLETE_ATTR] = True
                    total += int(as_dataset(copied["actions"], target, new, "actions").shape[0])
            for key, members in masks_of[i].items():
                masks.setdefault(key, []).extend(new_names[(i, d)] for d in demos if d in members)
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
    with RobomimicReader(target) as check:
        if len(check.demos()) != len(new_names):
            raise DatasetError(f"{target}: wrote {len(new_names)} demos, read back {len(check.demos())}")
    return len(new_names)
