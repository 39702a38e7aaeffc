"""Read a LeRobot v3.0 folder through the reader protocol (:mod:`dq_datasets.protocol`).

The episodes are rebuilt as the importer rebuilds them (exactly, from DQ's sidecar, for DQ's
own exports; from LeRobot's features otherwise, with obs keys, env, robot and control rate as
far as the folder says them: :mod:`dq_datasets.lerobot.native`) and held in memory, so a view over the folder
gives the same table and metrics as one over the HDF5 file it was exported from. Loaded folders
are cached (a few, keyed by their files' sizes and times: :func:`folder_identity`).

Filter keys are those the export carried in DQ's sidecar plus those DQ wrote beside the folder
(:mod:`dq_datasets.lerobot.lists`), read afresh by each reader.
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from dq_datasets.hdf5.layout import ClosingContext, guard_h5, sort_demos
from dq_datasets.lerobot.import_ import ImportReport, converter, iter_records
from dq_datasets.lerobot.lists import read_lists
from dq_datasets.lerobot.native import native_robot, native_task
from dq_datasets.lerobot.read import LeRobotSource
from dq_datasets.schema import (
    DatasetClosedError,
    DemoNotFoundError,
    EpisodeRecord,
    FilterKeyNotFoundError,
    MissingFieldError,
)
from dq_datasets.robots import robot_descriptor
from dq_embodiment.schema import Embodiment
from dq_datasets.tasks import TaskDescriptor, task_descriptor

__all__ = ["LeRobotReader", "CACHE_SIZE", "folder_identity", "folder_key"]

CACHE_SIZE = 4


@dataclass(frozen=True)
class _Loaded:
    episodes: dict[str, EpisodeRecord]
    order: list[str]
    masks: dict[str, list[str]]
    env_args: dict[str, Any] | None
    exact: bool
    index: dict[str, int]  # demo name -> LeRobot episode index
    info: dict[str, Any]  # meta/info.json
    notes: tuple[str, ...]  # what the reading noted (absent videos, stale totals, split columns, ...)


_CACHE: OrderedDict[tuple[str, tuple[tuple[str, int, int], ...], bool], _Loaded] = OrderedDict()


def folder_key(root: Path) -> tuple[tuple[str, int, int], ...]:
    """(relative path, mtime, size) of every file of the folder: changes when any file does."""
    out = []
    for p in sorted(root.rglob("*")):
        if p.is_file():
            st = os.stat(p)
            out.append((str(p.relative_to(root)), st.st_mtime_ns, st.st_size))
    return tuple(out)


def folder_identity(root: str | Path) -> str:
    """The version of a LeRobot folder: a digest of every file's relative path, size and mtime
    (:func:`folder_key`), the same in every process."""
    from dq_datasets.schema import DatasetFileNotFoundError

    root = Path(root)
    if not root.is_dir():
        raise DatasetFileNotFoundError(f"{root}: no such dataset folder")
    text = "\n".join(f"{rel}|{size}|{mtime}" for rel, mtime, size in folder_key(root))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _load(root: Path, use_sidecar: bool) -> _Loaded:
    key = (str(root.resolve()), folder_key(root), use_sidecar)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    with guard_h5(root, extra=(pa.ArrowException,)):
        src = LeRobotSource(root)
        report = ImportReport(root, len(src.episodes), sum(e.length for e in src.episodes), exact=False)
        conv, car, names = converter(src, use_sidecar, report)
        episodes = dict(zip(names, iter_records(src, conv)))
        loaded = _Loaded(episodes, sort_demos(names) if all(n.startswith("demo_") and n[5:].isdigit() for n in names) else names,
                         conv.masks(names), conv.env_args(), car is not None, {n: i for i, n in enumerate(names)}, src.info,
                         tuple(report.notes))
    _CACHE[key] = loaded
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return loaded


class LeRobotReader(ClosingContext):
    """Read-only access to a LeRobot v3.0 folder with :class:`~dq_datasets.hdf5.RobomimicReader`'s
    interface (the reader protocol). ``use_sidecar=False`` ignores DQ's sidecar."""

    def __init__(self, root: str | Path, *, use_sidecar: bool = True) -> None:
        self.path = Path(root)
        self._data: _Loaded | None = _load(self.path, use_sidecar)
        self._masks = {**self._data.masks, **read_lists(self.path, self._data.order)}

    @property
    def _d(self) -> _Loaded:
        if self._data is None:
            raise DatasetClosedError(f"{self.path}: reader is closed")
        return self._data

    @property
    def exact(self) -> bool:
        """Whether the episodes were rebuilt from DQ's sidecar (bit-exact with the source)."""
        return self._d.exact

    def _ep(self, demo: str) -> EpisodeRecord:
        try:
            return self._d.episodes[demo]
        except KeyError:
            raise DemoNotFoundError(f"{self.path}: no demo {demo!r} ({len(self._d.order)} demos)") from None

    # -- file level
    def identity(self) -> str:
        """The folder's version (:func:`folder_identity`): changes when any of its files does."""
        return folder_identity(self.path)

    def episode_index(self, demo: str) -> int:
        """The LeRobot episode index of ``demo``."""
        self._ep(demo)
        return self._d.index[demo]

    def demos(self) -> list[str]:
        return list(self._d.order)

    def incomplete_demos(self) -> list[str]:
        return []

    def __len__(self) -> int:
        return len(self._d.order)

    def __iter__(self) -> Iterator[str]:
        return iter(self.demos())

    def __contains__(self, demo: object) -> bool:
        return demo in self._d.episodes

    @property
    def env_args(self) -> dict[str, Any] | None:
        return self._d.env_args

    @property
    def notes(self) -> tuple[str, ...]:
        """What reading the folder noted and went on from: absent video files, stale totals in
        ``info.json``, columns split into obs keys by their names, ..."""
        return self._d.notes

    @property
    def task(self) -> TaskDescriptor:
        """From the sidecar's ``env_args``; for a folder without one from those ``meta/info.json``
        carries, else :class:`~dq_datasets.tasks.UnknownTaskError` (:mod:`dq_datasets.lerobot.native`)."""
        env = self.env_args
        if not self._d.exact and env is not None:
            return native_task(env, self.path)
        return task_descriptor(env, source=str(self.path))

    @property
    def robot(self) -> Embodiment:
        """From the sidecar's ``env_args``; for a folder without one from those ``meta/info.json``
        carries, else the embodiment its ``meta/info.json`` describes (:func:`~dq_datasets.lerobot.native.native_robot`)."""
        env = self.env_args
        if not self._d.exact and env is not None:
            return native_robot(env, self.path, self._d.info)
        return robot_descriptor(env, source=str(self.path))

    def filter_keys(self) -> list[str]:
        """The sidecar's filter keys and those kept beside the folder (sorted)."""
        _ = self._d  # raises once closed
        return sorted(self._masks)

    def mask(self, name: str) -> list[str]:
        _ = self._d  # raises once closed
        if name not in self._masks:
            raise FilterKeyNotFoundError(f"{self.path}: no filter key {name!r}; filter keys: {self.filter_keys()}")
        return list(self._masks[name])

    # -- per demo
    def num_samples(self, demo: str, *, check: bool = True) -> int:
        return self._ep(demo).num_samples

    def check(self, demo: str) -> int:
        return self._ep(demo).num_samples

    def metadata(self, demo: str) -> dict[str, Any]:
        return dict(self._ep(demo).metadata)

    def seed(self, demo: str) -> int | None:
        return self._ep(demo).seed

    def model_file(self, demo: str) -> str | None:
        return self._ep(demo).model_file

    def _arrays(self, demo: str) -> dict[str, np.ndarray]:
        ep = self._ep(demo)
        out: dict[str, np.ndarray] = {"actions": ep.actions, "rewards": ep.rewards, "dones": ep.dones}
        for name in ("states", "executed_actions", "successes", "task_stages"):
            value = getattr(ep, name)
            if value is not None:
                out[name] = value
        out.update({f"obs/{k}": v for k, v in (ep.obs or {}).items()})
        out.update({f"next_obs/{k}": v for k, v in (ep.next_obs or {}).items()})
        return out

    def fields(self, demo: str) -> list[str]:
        return sorted(self._arrays(demo))

    def obs_keys(self, demo: str, group: str = "obs") -> list[str]:
        ep = self._ep(demo)
        return sorted((ep.obs if group == "obs" else ep.next_obs) or {})

    def has(self, demo: str, field: str) -> bool:
        return field in self._arrays(demo)

    def shape(self, demo: str, field: str) -> tuple[int, ...]:
        arrays = self._arrays(demo)
        if field not in arrays:
            raise MissingFieldError(str(self.path), demo, field, f"not in this demo; it has {sorted(arrays)}")
        return tuple(np.shape(arrays[field]))

    def array(self, demo: str, field: str) -> np.ndarray:
        arrays = self._arrays(demo)
        if field not in arrays:
            raise MissingFieldError(str(self.path), demo, field, f"not in this demo; it has {sorted(arrays)}")
        return np.array(arrays[field], copy=True)

    def episode(self, demo: str, keys: Iterable[str] | None = None) -> EpisodeRecord:
        ep = self._ep(demo)
        if keys is None:
            return ep
        keys = list(keys)
        missing = [k for k in keys if k not in (ep.obs or {})]
        if missing:
            raise MissingFieldError(str(self.path), demo, f"obs/{missing[0]}")
        pick = lambda d: None if d is None else {k: d[k] for k in keys}  # noqa: E731
        return EpisodeRecord(**{**ep.__dict__, "obs": pick(ep.obs), "next_obs": pick(ep.next_obs)})

    def episodes(self, demos: Iterable[str] | None = None, keys: Iterable[str] | None = None) -> Iterator[EpisodeRecord]:
        for demo in self.demos() if demos is None else demos:
            yield self.episode(demo, keys)

    # -- lifecycle
    @property
    def closed(self) -> bool:
        return self._data is None

    def close(self) -> None:
        self._data = None

    def __repr__(self) -> str:
        return f"LeRobotReader({str(self.path)!r}, {'closed' if self._data is None else f'{len(self)} demos'})"
