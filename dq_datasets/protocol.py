"""The reader protocol: what views, metrics and exports need from a stored dataset.

Three backends implement it: :class:`~dq_datasets.hdf5.RobomimicReader` (robomimic HDF5, lazy),
:class:`~dq_datasets.lerobot.reader.LeRobotReader` (a LeRobot v3.0 or v2.1 folder, rebuilt exactly
from DQ's sidecar when it has one) and :class:`~dq_datasets.act.reader.ActReader` (an ACT / ALOHA
folder of ``episode_<N>.hdf5`` files, lazy). :func:`open_reader` picks the backend from the path:
a folder of ``episode_<N>.hdf5`` files without ``meta/info.json`` is ACT, another folder LeRobot, a
file robomimic HDF5; a ``user/name`` that is no path is a LeRobot repo id in LeRobot's cache
(:func:`~dq_datasets.locate.resolve_dataset`). :func:`dataset_identity` gives the version
:meth:`EpisodeReader.identity` gives without opening the dataset. All raise the dataset layer's typed errors: a missing
demo :class:`~dq_datasets.schema.DemoNotFoundError`, an unknown filter key
:class:`~dq_datasets.schema.FilterKeyNotFoundError`, a bad input
:class:`~dq_datasets.schema.MalformedDatasetError`.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from dq_datasets.holding import lend
from dq_datasets.locate import resolve_dataset
from dq_datasets.schema import DatasetFileNotFoundError, EpisodeRecord
from dq_embodiment.schema import Embodiment
from dq_datasets.tasks import TaskDescriptor

__all__ = ["EpisodeReader", "dataset_identity", "open_reader"]


@runtime_checkable
class EpisodeReader(Protocol):
    """Read-only access to the demos of one stored dataset (use as a context manager)."""

    path: Path

    def identity(self) -> str:
        """The stored data's version: a string that changes when the data does (for a robomimic
        file its size and mtime, for a LeRobot folder a digest of its files' sizes and mtimes);
        the same in every process."""
        ...

    def demos(self) -> list[str]:
        """Finished demo names, in the dataset's order."""
        ...

    def num_samples(self, demo: str, *, check: bool = True) -> int:
        """Steps of ``demo``."""
        ...

    def check(self, demo: str) -> int:
        """Check ``demo`` can be read (raise :class:`MalformedDatasetError` if not); its length."""
        ...

    def metadata(self, demo: str) -> dict[str, Any]:
        """Per-demo metadata (operator, tier, success, ...)."""
        ...

    def seed(self, demo: str) -> int | None: ...

    def model_file(self, demo: str) -> str | None: ...

    def fields(self, demo: str) -> list[str]:
        """Per-step arrays of ``demo`` (``actions``, ``obs/<key>``, ...)."""
        ...

    def obs_keys(self, demo: str, group: str = "obs") -> list[str]: ...

    def has(self, demo: str, field: str) -> bool: ...

    def shape(self, demo: str, field: str) -> tuple[int, ...]:
        """The shape of one array by field, without reading it where the backend can."""
        ...

    def array(self, demo: str, field: str) -> np.ndarray:
        """One array by field, e.g. ``array("demo_0", "obs/object")``."""
        ...

    def episode(self, demo: str, keys: Iterable[str] | None = None) -> EpisodeRecord: ...

    def filter_keys(self) -> list[str]:
        """Names of the filter keys (named demo subsets), sorted: for a LeRobot folder those of
        DQ's sidecar and those DQ wrote beside it (:mod:`dq_datasets.filter_keys`)."""
        ...

    def mask(self, name: str) -> list[str]: ...

    @property
    def env_args(self) -> dict[str, Any] | None: ...

    @property
    def task(self) -> TaskDescriptor: ...

    @property
    def robot(self) -> Embodiment: ...

    def close(self) -> None: ...

    def __enter__(self) -> Any: ...

    def __exit__(self, *exc: object) -> None: ...


def open_reader(path: str | Path) -> EpisodeReader:
    """The reader for ``path`` (or a LeRobot repo id in LeRobot's cache: :func:`~dq_datasets.locate.resolve_dataset`):
    an ACT episode folder, a LeRobot folder or a robomimic HDF5 file; inside a
    :func:`~dq_datasets.holding.holding` block of the same dataset, the reader it holds (lent)."""
    p = resolve_dataset(path)
    lent = lend(p, _open)
    return lent if lent is not None else _open(p)


def _open(p: Path) -> EpisodeReader:
    if p.is_dir():
        from dq_datasets.act.layout import is_act_folder

        if is_act_folder(p):
            from dq_datasets.act.reader import ActReader

            return ActReader(p)
        from dq_datasets.lerobot.reader import LeRobotReader

        return LeRobotReader(p)
    if not p.is_file():
        raise DatasetFileNotFoundError(f"{p}: no such dataset file or folder")
    from dq_datasets.hdf5.reader import RobomimicReader

    return RobomimicReader(p)


def dataset_identity(path: str | Path) -> str:
    """:meth:`EpisodeReader.identity` of the dataset at ``path`` (or repo id), without opening it."""
    p = resolve_dataset(path)
    if p.is_dir():
        from dq_datasets.act.layout import act_folder_identity, is_act_folder

        if is_act_folder(p):
            return act_folder_identity(p)
        from dq_datasets.lerobot.reader import folder_identity

        return folder_identity(p)
    from dq_datasets.hdf5.reader import file_identity

    return file_identity(p)
