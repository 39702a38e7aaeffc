"""A robomimic file of another file's demos with rendered camera frames added (``dq render``).

:class:`FramesWriter` writes each demo of ``source`` it is handed into ``target``, copied bit for
bit (every array, group and attribute, by HDF5's object copy) with ``obs/<key>`` added per frame
key and, where the demo has a ``next_obs`` group, ``next_obs/<key>`` (the frame of the next
state: robomimic's ``dataset_states_to_obs`` layout). Frame arrays are gzip-compressed with
``frames_per_chunk`` frames per chunk, so one frame reads without inflating its neighbours.

A demo is built under ``/dq_partial`` and moved into ``/data`` only once complete (with
``@dq_complete``), so ``/data`` holds finished demos only; reopening a partly written target
drops ``/dq_partial`` and continues after the finished demos. ``/data``'s attributes are the
source's (each with its stored type), with ``env_args`` replaced, ``total`` counted over the
written demos and ``@dq_render`` the recipe (JSON) a rerun must match. :meth:`FramesWriter.finish`
writes the source's filter keys: its ``mask`` group copied as is when every demo was written,
else each key restricted to the written demos. The source is only read.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dq_datasets.hdf5.layout import (
    COMPLETE_ATTR,
    DQ_FORMAT,
    DQ_FORMAT_ATTR,
    ClosingContext,
    as_group,
    guard_h5,
    int_attr,
    open_h5,
    sort_demos,
)
from dq_datasets.hdf5.masks import MASK_GROUP, write_mask
from dq_datasets.hdf5.reader import RobomimicReader
from dq_datasets.hdf5.watchdog import probe_attributes
from dq_datasets.schema import DatasetError, OutputExistsError
from dq_errors import InvalidArgument

__all__ = ["FramesWriter", "PARTIAL_GROUP", "RECIPE_ATTR"]

PARTIAL_GROUP = "dq_partial"
RECIPE_ATTR = "dq_render"
_DERIVED_ATTRS = frozenset({"total", "env_args", RECIPE_ATTR})


def _copy_attr(src: h5py.AttributeManager, dst: h5py.AttributeManager, name: str) -> None:
    """``src[name]`` into ``dst`` with its stored type and shape."""
    aid = src.get_id(name)
    dst.create(name, src[name], shape=aid.shape, dtype=aid.dtype)


class FramesWriter(ClosingContext):
    """Write ``demos`` of ``source`` with frames into ``target`` (new, or partly written by the same
    recipe: :attr:`done` lists its finished demos). ``recipe``: JSON-able, what identifies the
    frames (cameras, size, source identity); a target written by another recipe is refused."""

    def __init__(self, target: str | Path, source: str | Path, demos: Sequence[str], *,
                 env_args: Mapping[str, Any], recipe: Mapping[str, Any], frames_per_chunk: int = 1) -> None:
        self.target, self.source = Path(target), Path(source)
        self._out: h5py.File | None = None
        self._src: h5py.File | None = None
        if self.target.exists() and self.target.resolve() == self.source.resolve():
            raise InvalidArgument(f"{self.target}: the output must be another file than the source")
        if isinstance(frames_per_chunk, bool) or not isinstance(frames_per_chunk, int) or frames_per_chunk < 1:
            raise InvalidArgument(f"frames_per_chunk must be a positive integer, got {frames_per_chunk!r}")
        self.chunk = frames_per_chunk
        self.demos = list(demos)
        probe_attributes(self.source, self.demos)  # the group copy reads every attribute: bound it first
        with RobomimicReader(self.source) as r:
            self.lengths = {d: r.check(d) for d in self.demos}
            self._masks = {k: r.mask(k) for k in r.filter_keys()}
            self._every_demo = sorted(self.demos) == sorted(r.demos())
        self._recipe = json.dumps(dict(recipe), sort_keys=True)
        self._src = open_h5(self.source, "r")
        existed = self.target.exists()
        self._out = open_h5(self.target, "r+" if existed else "x")
        try:
            with guard_h5(self.target):
                self.done = self._setup(existed, json.dumps(dict(env_args), indent=4))
        except BaseException:
            self.close()
            raise

    def _setup(self, existed: bool, env_json: str) -> list[str]:
        out, src = self._require(), self._source()
        if existed:
            data = out.get("data")
            stored = data.attrs.get(RECIPE_ATTR) if isinstance(data, h5py.Group) else None
            if isinstance(stored, bytes):
                stored = stored.decode()
            if stored is None or json.loads(stored) != json.loads(self._recipe):
                raise OutputExistsError(f"{self.target}: exists and was not rendered from {self.source} with these "
                                        "cameras and size; use another --out (or rerun the command that wrote it)")
            if PARTIAL_GROUP in out:
                del out[PARTIAL_GROUP]
            assert isinstance(data, h5py.Group)
        else:
            data = out.create_group("data")
            src_data = as_group(src["data"], self.source, field="data")
            for name in src_data.attrs:
                if name not in _DERIVED_ATTRS:
                    _copy_attr(src_data.attrs, data.attrs, name)
            data.attrs["env_args"] = env_json
            data.attrs[RECIPE_ATTR] = self._recipe
            data.attrs[DQ_FORMAT_ATTR] = np.int64(DQ_FORMAT)
        done = sort_demos(n for n in data.keys() if COMPLETE_ATTR in data[n].attrs)
        unknown = [n for n in done if n not in self.lengths]
        if unknown:
            raise OutputExistsError(f"{self.target}: holds demos {unknown[:5]} that are not among the ones to render; "
                                    "use another --out")
        self._total = sum(self.lengths[n] for n in done)
        data.attrs["total"] = np.int64(self._total)
        out.flush()
        return done

    def _require(self) -> h5py.File:
        if self._out is None:
            raise DatasetError(f"{self.target}: writer is closed")
        return self._out

    def _source(self) -> h5py.File:
        if self._src is None:
            raise DatasetError(f"{self.target}: writer is closed")
        return self._src

    def add_demo(self, demo: str, frames: Mapping[str, np.ndarray]) -> None:
        """Copy ``demo`` with ``frames`` (per key ``T + 1`` frames: ``obs`` gets the first ``T``,
        ``next_obs`` the last ``T``) and move it into ``/data``; flushed when this returns."""
        out, src = self._require(), self._source()
        if demo not in self.lengths:
            raise InvalidArgument(f"{self.source}: demo {demo} is not among the demos to render")
        steps = self.lengths[demo]
        for key, arr in frames.items():
            if arr.shape[:1] != (steps + 1,):
                raise InvalidArgument(f"{self.source}: demo {demo}, frames {key}: {arr.shape[0]} frames for {steps} "
                                      f"steps (expected {steps + 1})")
        with guard_h5(self.target, demo):
            part = out.require_group(PARTIAL_GROUP)
            if demo in part:
                del part[demo]
            src.copy(as_group(src["data"], self.source)[demo], part, name=demo)
            grp = as_group(part[demo], self.target, demo)
            groups = [("obs", slice(0, steps))] + ([("next_obs", slice(1, steps + 1))] if "next_obs" in grp else [])
            for group_name, rows in groups:
                group = grp.require_group(group_name)
                for key, arr in frames.items():
                    if key in group:
                        raise InvalidArgument(f"{self.source}: demo {demo} already has {group_name}/{key}")
                    chunks = (min(self.chunk, max(steps, 1)), *arr.shape[1:])
                    group.create_dataset(key, data=arr[rows], chunks=chunks, compression="gzip")
            if COMPLETE_ATTR not in grp.attrs:
                grp.attrs[COMPLETE_ATTR] = True
            out.flush()  # the demo's objects reach the disk before /data points at them
            out.move(f"{PARTIAL_GROUP}/{demo}", f"data/{demo}")
            self._total += steps
            data = as_group(out["data"], self.target, field="data")
            data.attrs["total"] = np.int64(self._total)
            out.flush()
        self.done.append(demo)

    def finish(self) -> None:
        """Write the filter keys and drop ``/dq_partial``; every demo must have been written."""
        out, src = self._require(), self._source()
        missing = [d for d in self.demos if d not in set(self.done)]
        if missing:
            raise DatasetError(f"{self.target}: demos {missing[:5]} were not written; cannot finish")
        with guard_h5(self.target):
            if PARTIAL_GROUP in out:
                del out[PARTIAL_GROUP]
            if self._every_demo and MASK_GROUP in src:
                if MASK_GROUP in out:
                    del out[MASK_GROUP]
                src.copy(src[MASK_GROUP], out, name=MASK_GROUP)
            else:
                written = set(self.done)
                for key, names in self._masks.items():
                    write_mask(out, key, [n for n in names if n in written], overwrite=True)
            total = int_attr(as_group(out["data"], self.target).attrs["total"], str(self.target), None, "@total")
            if total != sum(self.lengths.values()):
                raise DatasetError(f"{self.target}: @total {total} != {sum(self.lengths.values())} steps written")
            out.flush()

    def close(self) -> None:
        """Close both files; safe to call more than once."""
        for attr in ("_out", "_src"):
            f = getattr(self, attr, None)
            setattr(self, attr, None)
            if f is not None and f.id.valid:
                f.close()
