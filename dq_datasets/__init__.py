"""DQ's dataset layer: robomimic HDF5 and LeRobot v3.0 storage, views, metrics, curation.

What a user needs is importable from here (loaded lazily, so ``import dq_datasets.schema``, what
``dq_wrappers`` uses, stays light):

* reading: :func:`open_dataset` (a :class:`DatasetView` over a robomimic HDF5 file or a LeRobot
  v3.0 folder), :func:`open_reader` / :class:`EpisodeReader` (one stored dataset, demo by demo);
* writing: :class:`RobomimicWriter`, :class:`EpisodeRecord`, :func:`add_filter_keys`,
  :func:`export_lerobot` / :class:`ExportOptions`, :func:`import_lerobot`;
* task and robot facts: :class:`TaskDescriptor`, :func:`task_descriptor`, :class:`~dq_embodiment.schema.Embodiment`,
  :func:`robot_descriptor`;
* curation: the modules :mod:`~dq_datasets.filters`, :mod:`~dq_datasets.samplers`,
  :mod:`~dq_datasets.metrics`;
* errors: :class:`DatasetError` and its typed children (a missing file, demo or filter key, a
  filter key that exists, a malformed input).

>>> import dq_datasets
>>> dq_datasets.open_dataset is dq_datasets.views.open_dataset
True
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # for type checkers; at run time the names load lazily (below)
    from dq_datasets import filters, metrics, samplers, views
    from dq_datasets.filter_keys import add_filter_keys
    from dq_datasets.hdf5 import RobomimicWriter
    from dq_datasets.lerobot import ExportOptions, export_lerobot, import_lerobot
    from dq_datasets.protocol import EpisodeReader, open_reader
    from dq_datasets.robots import UnknownRobotError, robot_descriptor
    from dq_embodiment.schema import Embodiment
    from dq_datasets.schema import (
        DatasetError,
        DatasetFileNotFoundError,
        DemoNotFoundError,
        EpisodeRecord,
        FilterKeyExistsError,
        FilterKeyNotFoundError,
        MalformedDatasetError,
    )
    from dq_datasets.tasks import TaskDescriptor, UnknownTaskError, task_descriptor
    from dq_datasets.views import DatasetView, EpisodeRef, open_dataset

_NAMES = {
    "open_dataset": "views", "DatasetView": "views", "EpisodeRef": "views",
    "open_reader": "protocol", "EpisodeReader": "protocol",
    "RobomimicWriter": "hdf5", "add_filter_keys": "filter_keys",
    "export_lerobot": "lerobot", "ExportOptions": "lerobot", "import_lerobot": "lerobot",
    "TaskDescriptor": "tasks", "task_descriptor": "tasks", "UnknownTaskError": "tasks",
    "Embodiment": "robots", "robot_descriptor": "robots", "UnknownRobotError": "robots",
    "EpisodeRecord": "schema", "DatasetError": "schema", "MalformedDatasetError": "schema",
    "DatasetFileNotFoundError": "schema", "DemoNotFoundError": "schema", "FilterKeyNotFoundError": "schema",
    "FilterKeyExistsError": "schema",
}
_MODULES = ("filters", "samplers", "metrics", "views")

__all__ = [
    "DatasetError",
    "DatasetFileNotFoundError",
    "DatasetView",
    "DemoNotFoundError",
    "EpisodeReader",
    "EpisodeRecord",
    "EpisodeRef",
    "ExportOptions",
    "FilterKeyExistsError",
    "FilterKeyNotFoundError",
    "MalformedDatasetError",
    "RobomimicWriter",
    "Embodiment",
    "TaskDescriptor",
    "UnknownRobotError",
    "UnknownTaskError",
    "add_filter_keys",
    "export_lerobot",
    "filters",
    "import_lerobot",
    "metrics",
    "open_dataset",
    "open_reader",
    "robot_descriptor",
    "samplers",
    "task_descriptor",
    "views",
]


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        return getattr(importlib.import_module(f"dq_datasets.{_NAMES[name]}"), name)
    if name in _MODULES:
        return importlib.import_module(f"dq_datasets.{name}")
    raise AttributeError(f"module 'dq_datasets' has no attribute {name!r}")
