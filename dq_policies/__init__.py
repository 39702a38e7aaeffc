"""Policies: the protocol every actor implements, adapters, trainers on views, checkpoints.

``load_policy(spec)`` builds one from a string: a registry name, ``scripted:...``, ``sb3:...``
or a checkpoint path (see :mod:`dq_policies.registry`).
"""

from dq_policies.adapters import (
    CallablePolicy,
    RandomPolicy,
    SB3Policy,
    ScriptedOperatorPolicy,
)
from dq_policies.protocol import Policy, PolicyError
from dq_policies.registry import load_policy, register_policy, registered_policies

__all__ = [
    "CallablePolicy",
    "Policy",
    "PolicyError",
    "RandomPolicy",
    "SB3Policy",
    "ScriptedOperatorPolicy",
    "load_policy",
    "register_policy",
    "registered_policies",
]
