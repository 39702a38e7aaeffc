"""Policies: the protocol every actor implements, adapters, trainers on views, checkpoints."""

from dq_policies.protocol import Policy, PolicyError

__all__ = ["Policy", "PolicyError"]
