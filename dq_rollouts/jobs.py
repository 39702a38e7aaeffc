"""What the rollout engine runs: seeded episode jobs and their results.

An :class:`EpisodeJob` is everything that decides one episode: the env (:class:`EnvSpec`), the
policy (a spec string, :func:`dq_policies.load_policy`), the reset seed, the policy seed, the
action-noise sigma, whether and what to record, and when the episode ends. Running a job is a
pure function of it, whichever process or machine runs it and whatever ran there before, so a
plan gives the same results on any backend and any worker count, and a rerun can skip jobs
whose results are already stored.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from dq_datasets.schema import EpisodeRecord
from dq_errors import InvalidArgument

__all__ = ["EnvSpec", "EpisodeJob", "EpisodeResult", "Job", "Record", "RenderJob", "RenderResult", "Result",
           "check_positive", "check_sigma", "derive_seed"]

Record = Literal["none", "success", "all"]


def derive_seed(*parts: int) -> int:
    """A 32-bit seed that is a pure function of ``parts`` (``numpy.random.SeedSequence``)."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0])


def check_positive(name: str, value: Any, *, optional: bool = False) -> None:
    """:class:`InvalidArgument` unless ``value`` is a positive integer (or ``None`` if ``optional``)."""
    if optional and value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InvalidArgument(f"{name} must be a positive integer, got {value!r}")


def check_sigma(sigma: Any) -> float:
    """``sigma`` as a float; :class:`InvalidArgument` unless finite and >= 0."""
    try:
        value = float(sigma)
    except (TypeError, ValueError):
        raise InvalidArgument(f"sigma must be a number >= 0, got {sigma!r}") from None
    if not math.isfinite(value) or value < 0:
        raise InvalidArgument(f"sigma must be finite and >= 0, got {sigma!r}")
    return value


@dataclass(frozen=True)
class EnvSpec:
    """The env of a job: ``gym.make(env_id, max_episode_steps=horizon[, env_kwargs=...][, cameras=...,
    camera_size=...])``.

    ``env_kwargs_json`` (robomimic ``env_args["env_kwargs"]`` as JSON) rebuilds the env a dataset
    or checkpoint was recorded in; ``None`` uses the suite's defaults for ``env_id``. ``cameras``
    (none by default) adds their ``camera_size`` square frames to the observation
    (:mod:`dq_envs.cameras`).
    """

    env_id: str
    horizon: int
    env_kwargs_json: str | None = None
    cameras: tuple[str, ...] = ()
    camera_size: int = 84

    def __post_init__(self) -> None:
        check_positive("horizon", self.horizon)
        check_positive("camera_size", self.camera_size)

    @classmethod
    def from_env_args(cls, env_args: dict[str, Any], horizon: int | None) -> EnvSpec:
        """The env that robomimic ``env_args`` describe (a DQ task), with ``horizon`` steps (None:
        the task's registered horizon)."""
        from dq_envs.config import TASKS, env_id

        name = env_args.get("env_name")
        tasks = [t for t, cfg in TASKS.items() if cfg.robosuite_env == name]
        if not tasks:
            raise InvalidArgument(f"env_args env_name {name!r} is not a task of the DQ suite ({sorted(TASKS)})")
        kwargs = env_args.get("env_kwargs")
        if isinstance(kwargs, dict) and "env_name" not in kwargs:
            kwargs = {**kwargs, "env_name": name}  # robomimic's files keep env_name beside env_kwargs
        steps = TASKS[tasks[0]].default_horizon if horizon is None else int(horizon)
        return cls(env_id(tasks[0]), steps, None if kwargs is None else json.dumps(kwargs, sort_keys=True))


@dataclass(frozen=True)
class EpisodeJob:
    """One seeded episode.

    Attributes:
        env: which env, and the horizon.
        policy: a policy spec (:func:`dq_policies.load_policy`); in-process backends may map it
            to an in-memory policy object instead.
        reset_seed: ``env.reset(seed=...)``: the initial state, and the noise stream.
        policy_seed: ``policy.reset(seed=...)``: the policy's own randomness.
        sigma: ``ActionNoise`` standard deviation on the non-gripper action columns (0: no noise wrapper).
        record: ``"none"``, ``"success"`` (keep the record of a successful episode) or ``"all"``.
        end_on_success: end the episode at the first success (robomimic's rollouts); otherwise
            it ends at the horizon or when the policy reports ``done`` (scripted operators).
        metadata: per-episode metadata stored with a recorded episode.
        stream, index: the job's place in its plan (a stream of attempts, attempt number).
    """

    env: EnvSpec
    policy: str
    reset_seed: int
    policy_seed: int
    sigma: float = 0.0
    record: Record = "none"
    end_on_success: bool = False
    metadata: tuple[tuple[str, Any], ...] = ()
    stream: int = 0
    index: int = 0

    def __post_init__(self) -> None:
        check_sigma(self.sigma)
        if self.record not in ("none", "success", "all"):
            raise InvalidArgument(f"record must be 'none', 'success' or 'all', got {self.record!r}")


@dataclass
class EpisodeResult:
    """What one job gave: success (``info["is_success"]`` at the last step), steps, the highest
    rubric stage reached (``info["task_stage"]``), an error (the policy raised, returned NaN or
    a wrong shape: the episode counts as failed), and the record when the job asked for it."""

    job: EpisodeJob
    success: bool
    steps: int
    max_stage: int
    error: str | None = None
    record: EpisodeRecord | None = None
    wall_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)
    cpu_s: float = 0.0  # CPU seconds of the worker process for this episode (robust to other tenants)

    def summary(self) -> dict[str, Any]:
        """JSON-able per-episode result (no arrays)."""
        return {
            "stream": self.job.stream, "index": self.job.index, "policy": self.job.policy,
            "reset_seed": self.job.reset_seed, "policy_seed": self.job.policy_seed, "sigma": self.job.sigma,
            "success": self.success, "steps": self.steps, "max_stage": self.max_stage, "error": self.error,
        }


@dataclass(frozen=True)
class RenderJob:
    """Render one stored demo's camera frames from its states (``dq render``).

    The worker opens ``source`` read-only itself, reads ``demo``'s ``states`` (and ``actions``,
    ``@model_file``), and renders ``env.cameras`` at every state: a pure function of the job.
    """

    env: EnvSpec
    source: str
    demo: str
    stream: int = 0
    index: int = 0


@dataclass
class RenderResult:
    """The frames of a :class:`RenderJob`: per ``<camera>_image`` key ``T + 1`` frames (the frame of
    each stored state, then the one after the last action), or the error that stopped it."""

    job: RenderJob
    frames: dict[str, np.ndarray] = field(default_factory=dict)
    steps: int = 0
    error: str | None = None
    wall_s: float = 0.0

    @property
    def success(self) -> bool:
        return self.error is None


Job = EpisodeJob | RenderJob
Result = EpisodeResult | RenderResult
