"""DQ's dataset layer: robomimic HDF5 storage, views, metrics, and writers to other formats.

``open_dataset(path)`` returns a :class:`~dq_datasets.views.DatasetView`. The names below load
lazily, so ``import dq_datasets.schema`` (what ``dq_wrappers`` uses) stays light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # for type checkers; at run time the names load lazily (below)
    from dq_datasets.views import DatasetView, EpisodeRef, open_dataset

__all__ = ["open_dataset", "DatasetView", "EpisodeRef"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from dq_datasets import views

        return getattr(views, name)
    raise AttributeError(f"module 'dq_datasets' has no attribute {name!r}")
