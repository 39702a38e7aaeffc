"""Policies: the protocol every actor implements, adapters, trainers on views, checkpoints.

``load_policy(spec)`` builds one from a string: a registry name, ``scripted:...``, ``sb3:...``
or a checkpoint path (see :mod:`dq_policies.registry`). Training: ``train(view, load_config(name),
seed=..., out_dir=...)`` (:mod:`dq_policies.trainer`), whose checkpoints load with
``load_checkpoint_policy``. The torch-backed names load on first use, so ``import dq_policies``
stays light.

>>> from dq_policies import Policy, load_policy
>>> isinstance(load_policy("random"), Policy)
True
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy and torch load: see dq_numerics)

import importlib
from typing import TYPE_CHECKING, Any

from dq_policies.adapters import (
    CallablePolicy,
    RandomPolicy,
    SB3Policy,
    ScriptedOperatorPolicy,
)
from dq_policies.protocol import Policy, PolicyError
from dq_policies.registry import load_policy, register_policy, registered_policies

if TYPE_CHECKING:  # for type checkers; at run time these load lazily (below)
    from dq_policies.checkpoint import CheckpointError, CheckpointPolicy, load_checkpoint_policy
    from dq_policies.config import (
        BCMLPModel,
        BCRNNModel,
        ConfigError,
        DiffusionModel,
        PolicyConfig,
        TrainOptions,
        config_names,
        load_config,
    )
    from dq_policies.trainer import TrainResult, train

_LAZY = {
    "train": "trainer", "TrainResult": "trainer",
    "load_config": "config", "config_names": "config", "PolicyConfig": "config", "TrainOptions": "config",
    "BCRNNModel": "config", "BCMLPModel": "config", "DiffusionModel": "config", "ConfigError": "config",
    "load_checkpoint_policy": "checkpoint", "CheckpointPolicy": "checkpoint", "CheckpointError": "checkpoint",
}

__all__ = [
    "BCMLPModel",
    "BCRNNModel",
    "CallablePolicy",
    "CheckpointError",
    "CheckpointPolicy",
    "ConfigError",
    "DiffusionModel",
    "Policy",
    "PolicyConfig",
    "PolicyError",
    "RandomPolicy",
    "SB3Policy",
    "ScriptedOperatorPolicy",
    "TrainOptions",
    "TrainResult",
    "config_names",
    "load_checkpoint_policy",
    "load_config",
    "load_policy",
    "register_policy",
    "registered_policies",
    "train",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"dq_policies.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'dq_policies' has no attribute {name!r}")
