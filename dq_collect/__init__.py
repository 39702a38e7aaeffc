"""Collection of demonstration datasets from the suite's scripted operators.

* :mod:`dq_collect.recipe` - dataset recipes (``datasets/*.toml``): operator mixes and sizes;
* :mod:`dq_collect.episodes` - one worker's job: run attempts of one operator, record them;
* :mod:`dq_collect.runner` - the deterministic, resumable, parallel collection into HDF5;
* :mod:`dq_collect.masks` - robomimic filter keys for a collected set.

This package sits above ``dq_envs``, ``dq_wrappers`` and ``dq_datasets`` and imports all three.
"""

from dq_collect.recipe import OperatorSlot, Recipe, load_recipe
from dq_collect.runner import CollectionSummary, collect

__all__ = ["CollectionSummary", "OperatorSlot", "Recipe", "collect", "load_recipe"]
