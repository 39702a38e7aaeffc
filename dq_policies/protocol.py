"""The policy protocol: what the rollout engine drives (collection, evaluation, augmentation).

A policy maps observations to actions of the env's action space. It is told when an episode
starts (``reset``), may keep state between steps (an RNN's hidden state, an action chunk queue),
and has a batched form for ``n`` envs stepped in lock step.

``reset(env=...)`` hands the (unwrapped DQ) env to policies that need privileged access, such as
the scripted operators, which read the simulator; learned policies ignore it. ``seed`` seeds the
policy's own randomness for that episode (a GMM sample, diffusion noise), never the env's.

Observations are the env's dict (``{key: array}``); in the batched form every value has a leading
``n``. Actions are float arrays of shape ``(action_dim,)`` / ``(n, action_dim)``.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from dq_errors import DQError

__all__ = ["Policy", "PolicyError"]


class PolicyError(DQError):
    """A policy cannot be built, loaded or run (unknown name, bad checkpoint, wrong shape)."""


@runtime_checkable
class Policy(Protocol):
    #: A stable identity recorded with every rollout (registry name, or checkpoint path + hash).
    policy_id: str

    def reset(self, *, seed: int | None = None, env: Any | None = None, n: int = 1) -> None:
        """Start a new episode (``n`` parallel episodes for ``act_batch``)."""
        ...

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """One action ``(action_dim,)`` for one observation dict."""
        ...

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Actions ``(n, action_dim)`` for observations with a leading ``n``."""
        ...
