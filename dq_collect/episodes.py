"""The attempts of a collection as rollout-engine jobs.

Every attempt is a pure function of ``(dataset seed, operator position, attempt index)``: the
operator's personality (a ``scripted:<tier>-<operator seed>`` policy), the reset seed (nut
placement) and the operator's per-episode randomness (the policy seed, the same number) all
derive from it through ``numpy.random.SeedSequence``. Which process runs an attempt, and what ran
before it in that process, does not matter (the env reset is deterministic), so a collection is
the same for any worker count or backend.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from dq_collect.recipe import Recipe
from dq_envs.operators.roster import OperatorSlot, operator_seed
from dq_policies.registry import scripted_spec
from dq_rollouts.jobs import EnvSpec, EpisodeJob, Record

__all__ = ["attempt_jobs", "attempt_seed", "operator_policy"]

_ATTEMPT_STREAM = 2


def attempt_seed(dataset_seed: int, position: int, attempt: int) -> int:
    ss = np.random.SeedSequence([dataset_seed, _ATTEMPT_STREAM, position, attempt])
    return int(ss.generate_state(1)[0])


def operator_policy(slot: OperatorSlot, dataset_seed: int) -> str:
    """The policy spec of a recipe's operator (:func:`dq_policies.registry.scripted_spec`)."""
    return scripted_spec(slot.tier, operator_seed(dataset_seed, slot.position), slot.index)


def attempt_jobs(recipe: Recipe, slot: OperatorSlot, dataset_seed: int, meta: tuple[tuple[str, Any], ...],
                 record: Record = "success") -> Callable[[int], EpisodeJob]:
    """Attempt ``i`` of operator ``slot`` as an :class:`EpisodeJob` (the stream's job factory)."""
    env = EnvSpec(recipe.env_id, recipe.max_episode_steps)
    policy = operator_policy(slot, dataset_seed)

    def make(attempt: int) -> EpisodeJob:
        seed = attempt_seed(dataset_seed, slot.position, attempt)
        episode_meta = meta + (("operator", slot.name), ("tier", slot.tier), ("attempt", attempt))
        return EpisodeJob(env, policy, seed, seed, record=record, metadata=episode_meta)
    return make
