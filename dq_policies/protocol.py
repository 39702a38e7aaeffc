"""The policy protocol: what the rollout engine drives (collection, evaluation, augmentation).

A policy maps observations to actions of the env's action space. It is told when an episode
starts (``reset``), may keep state between steps (an RNN's hidden state, an action chunk queue),
and has a batched form for ``n`` envs stepped in lock step.

``reset(env=...)`` hands the (unwrapped DQ) env to policies that need privileged access, such as
the scripted operators, which read the simulator; learned policies ignore it. ``seed`` seeds the
policy's own randomness for that episode (a GMM sample, diffusion noise), never the env's; for
``n`` envs it is one seed per env (row ``i``'s draws come from ``seed[i]`` alone, so an episode
does not depend on the values of the other rows).

Observations are the env's dict (``{key: array}``); in the batched form every value has a leading
``n``. Actions are float arrays of shape ``(action_dim,)`` / ``(n, action_dim)``.

What the engine reads besides the actions (subclass :class:`Policy` to inherit the defaults):

* ``max_batch`` - how many envs one ``act_batch`` may drive (``1``: the engine runs episodes one
  at a time, e.g. a scripted operator that reads its one simulator; ``None``: any number);
* ``done`` - the policy ended its (single-env) episode itself (a scripted operator that has
  released the nut and retreated); ``False`` by default;
* ``episode_info()`` - facts about the single-env episode just run, stored in its metadata
  (``{}`` by default).

>>> class Zeros(Policy):
...     policy_id = "zeros"
...     def reset(self, *, seed=None, env=None, n=1): self.n = n
...     def act(self, obs): return np.zeros(7)
...     def act_batch(self, obs): return np.zeros((self.n, 7))
>>> p = Zeros(); p.reset(); (p.done, p.episode_info(), p.max_batch, isinstance(p, Policy))
(False, {}, None, True)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from dq_errors import DQError

__all__ = ["Policy", "PolicyError", "Seeds", "row_seeds"]

#: A policy seed: one int (``n == 1``, or one stream shared by all rows), one per env, or ``None``.
Seeds = int | Sequence[int] | None


class PolicyError(DQError):
    """A policy cannot be built, loaded or run (unknown name, bad checkpoint, wrong shape)."""


def row_seeds(seed: Seeds, n: int, policy_id: str = "policy") -> list[int | None]:
    """The per-env seeds of ``reset(seed=..., n=n)``: a sequence must have ``n`` entries; an int
    or ``None`` is one stream for all rows (returned as a one-element list)."""
    if seed is None or isinstance(seed, (int, np.integer)):
        return [None if seed is None else int(seed)]
    seeds = [int(s) for s in seed]
    if len(seeds) != n:
        raise PolicyError(f"{policy_id}: reset got {len(seeds)} seeds for n={n} envs")
    return seeds  # type: ignore[return-value]


@runtime_checkable
class Policy(Protocol):
    #: A stable identity recorded with every rollout (registry name, or checkpoint path + hash).
    policy_id: str
    #: Envs one ``act_batch`` may drive (``None``: any; ``1``: one episode at a time).
    max_batch: int | None = None

    def reset(self, *, seed: Seeds = None, env: Any | None = None, n: int = 1) -> None:
        """Start a new episode (``n`` parallel episodes for ``act_batch``, with one seed each)."""
        ...

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """One action ``(action_dim,)`` for one observation dict."""
        ...

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Actions ``(n, action_dim)`` for observations with a leading ``n``."""
        ...

    @property
    def done(self) -> bool:
        """The policy has ended its single-env episode itself."""
        return False

    def episode_info(self) -> dict[str, Any]:
        """Facts about the single-env episode just run (stored in its metadata)."""
        return {}
