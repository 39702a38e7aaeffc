"""Collection of demonstration datasets from the suite's scripted operators.

* :mod:`dq_collect.recipe` - dataset recipes (``datasets/*.toml``): operator mixes and sizes;
* :mod:`dq_collect.episodes` - an operator's attempts as engine jobs (seeds, policy spec);
* :mod:`dq_collect.runner` - the deterministic, resumable, parallel collection into HDF5;
* :mod:`dq_collect.masks` - robomimic filter keys for a collected set.

Collection runs on the rollout engine (:mod:`dq_rollouts`): each operator is a stream of seeded
``scripted:<tier>-<seed>`` policy episodes. This package sits above ``dq_envs``, ``dq_wrappers``,
``dq_datasets``, ``dq_policies`` and ``dq_rollouts``.
"""

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

from dq_collect.recipe import OperatorSlot, Recipe, load_recipe
from dq_collect.runner import CollectionSummary, collect

__all__ = ["Recipe", "OperatorSlot", "load_recipe", "collect", "CollectionSummary"]
