"""DQ's dataset layer: robomimic HDF5 storage, views, metrics, and writers to other formats.

``open_dataset(path)`` returns a :class:`~dq_datasets.views.DatasetView`. The names below load
lazily, so ``import dq_datasets.schema`` (what ``dq_wrappers`` uses) stays light.
"""

from __future__ import annotations

from typing import Any

__all__ = ["open_dataset", "DatasetView", "EpisodeRef"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from dq_datasets import views

        return getattr(views, name)
    raise AttributeError(f"module 'dq_datasets' has no attribute {name!r}")
