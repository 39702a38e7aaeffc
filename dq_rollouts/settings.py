"""How a rollout run is run, shared by collection, evaluation and augmentation: the seed, where
the episodes run (``workers`` local processes or a Ray cluster) and which env (id, horizon),
checked once here.

:class:`RunSettings` is a frozen dataclass; :class:`~dq_rollouts.evaluate.EvalOptions` and
:class:`~dq_rollouts.augment.AugmentOptions` extend it with what only they have, and
:func:`dq_collect.collect` builds one from its keywords. Every field is a keyword.

>>> run = RunSettings(seed=3, env_id="DQ/Lift-v0", horizon=200)
>>> spec = run.env_for(None, None)
>>> spec.env_id, spec.horizon, run.env_for(None, 300).horizon  # a policy's own horizon comes first
('DQ/Lift-v0', 200, 300)
>>> RunSettings(workers=0)
Traceback (most recent call last):
    ...
dq_errors.InvalidArgument: workers must be a positive integer, got 0
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dq_envs.config import DEFAULT_ENV_ID, default_horizon
from dq_errors import InvalidArgument
from dq_rollouts.jobs import EnvSpec, check_positive

if TYPE_CHECKING:
    from dq_policies.protocol import Policy
    from dq_rollouts.backends import Backend

__all__ = ["RunSettings", "env_spec"]


def env_spec(env_args: dict[str, Any] | None, horizon: int | None, env_id: str | None) -> EnvSpec:
    """The env of a run: ``env_args`` (when given and no ``env_id``), else ``env_id`` or the
    suite's default env; ``horizon`` or that env's registered horizon."""
    if env_args is not None and env_id is None:
        return EnvSpec.from_env_args(env_args, horizon)
    env = env_id or DEFAULT_ENV_ID
    return EnvSpec(env, int(horizon or default_horizon(env)))


@dataclass(frozen=True, kw_only=True)
class RunSettings:
    """``seed``: the run's seed (every episode's seeds derive from it; an integer >= 0);
    ``workers``: local worker processes (1: in this process); ``ray``: ``"auto"`` or a cluster
    address, to run the episodes as Ray tasks instead (``workers`` is then unused); ``env_id`` /
    ``horizon``: the env and steps per episode, ``None`` for the policy's or recipe's, else the
    default env and its registered horizon."""

    seed: int = 0
    workers: int = 1
    ray: str | None = None
    env_id: str | None = None
    horizon: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InvalidArgument(f"seed must be an integer >= 0, got {self.seed!r}")
        check_positive("workers", self.workers)
        if self.ray is not None and (not isinstance(self.ray, str) or not self.ray.strip()):
            raise InvalidArgument(f"ray must be 'auto' or a cluster address, got {self.ray!r}")
        if self.env_id is not None and (not isinstance(self.env_id, str) or not self.env_id):
            raise InvalidArgument(f"env_id must be an env id such as {DEFAULT_ENV_ID!r}, got {self.env_id!r}")
        check_positive("horizon", self.horizon, optional=True)

    @property
    def in_process(self) -> bool:
        """Whether the episodes run in this process (one worker, no Ray)."""
        return self.ray is None and self.workers == 1

    def policy_facts(self, spec: str) -> Any:
        """What the driver needs of a policy spec (its env_args and horizon, :func:`policy_env`):
        in process, the policy itself, loaded once for the driver and the episodes
        (:func:`dq_rollouts.worker.cached_policy`); else its metadata, without building the model
        (:func:`dq_policies.registry.policy_metadata`): the workers load it."""
        if self.in_process:
            from dq_rollouts.worker import cached_policy

            return cached_policy(spec)
        from dq_policies.registry import policy_metadata

        return policy_metadata(spec)

    def env_for(self, env_args: dict[str, Any] | None, horizon: int | None) -> EnvSpec:
        """The env for a policy or recipe that carries ``env_args`` / ``horizon`` (``None``
        where it carries none): this run's ``env_id`` overrides the ``env_args``, and the given
        ``horizon`` comes before this run's (:func:`env_spec`)."""
        return env_spec(env_args, horizon or self.horizon, self.env_id)

    def backend(self, *, policies: Mapping[str, Policy] | None = None, specs: list[str] | None = None) -> Backend:
        """Where the episodes run: Ray when ``ray`` is set, else ``workers`` local processes (in
        this process for one, or for in-memory ``policies``; see
        :func:`dq_rollouts.backends.make_backend`)."""
        from dq_rollouts.backends import make_backend

        return make_backend(self.workers, self.ray, policies=policies, specs=specs)
