"""Policy evaluation by rollouts: success rate with a 95 % Wilson interval, mean highest rubric
stage, episode lengths and per-episode results, on any backend.

Episode ``i`` of an evaluation with seed ``s`` resets the env with ``derive_seed(s, 0xE7A1, i)``
and the policy with ``derive_seed(s, 0xE7A2, i)``: the same episodes for any worker count or
backend, and for every checkpoint of a training run (comparable). Episodes end at the first
success (robomimic's rollouts) or at the horizon.

The env is rebuilt from the policy's ``env_args`` when it carries them (DQ checkpoints), with
the horizon the policy states (``rollout_horizon``; 400 for PH-style, 500 for MH-style training
sets) or ``EvalOptions.horizon`` / the env's registered horizon (:func:`dq_envs.config.default_horizon`).

>>> from dq_rollouts.evaluate import wilson_interval
>>> [round(x, 3) for x in wilson_interval(10, 10)]
[0.722, 1.0]
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dq_envs.config import DEFAULT_ENV_ID
from dq_policies.protocol import Policy
from dq_rollouts.jobs import (
    EnvSpec,
    EpisodeJob,
    EpisodeResult,
    check_positive,
    check_sigma,
    derive_seed,
)
from dq_rollouts.settings import RunSettings, env_spec

__all__ = [
    "DEFAULT_ENV_ID",
    "EvalOptions",
    "EvalResult",
    "evaluate",
    "make_evaluator",
    "env_spec",
    "policy_env",
    "wilson_interval",
]

_RESET_STREAM = 0xE7A1
_POLICY_STREAM = 0xE7A2


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (scipy's ``binomtest(...).proportion_ci``)."""
    if n == 0:
        return (math.nan, math.nan)
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


@dataclass(frozen=True, kw_only=True)
class EvalOptions(RunSettings):
    """How to evaluate: the :class:`~dq_rollouts.settings.RunSettings` (seed, workers, ray,
    env_id, horizon; ``env_id``/``horizon`` ``None``: from the policy's metadata, else the
    defaults) and ``episodes``; ``record``: write every rollout to this new HDF5 file
    (``RecordEpisodes``, with ``ActionNoise`` when ``sigma > 0``); ``envs_per_worker``: episodes
    a worker steps in lock step with one batched policy call per step (policies whose
    ``max_batch`` is 1 run one at a time; see :mod:`dq_rollouts.engine`)."""

    episodes: int = 50
    record: Path | None = None
    sigma: float = 0.0
    env_args: dict[str, Any] | None = None  # robomimic env_args, when the policy carries none
    envs_per_worker: int = 1

    def __post_init__(self) -> None:
        super().__post_init__()
        check_positive("episodes", self.episodes)
        check_positive("envs_per_worker", self.envs_per_worker)
        check_sigma(self.sigma)


@dataclass
class EvalResult:
    policy: str
    env_id: str
    horizon: int
    seed: int
    episodes: list[dict[str, Any]]
    wall_s: float = 0.0
    record: str | None = None
    env_steps: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.episodes)

    @property
    def successes(self) -> int:
        return sum(bool(e["success"]) for e in self.episodes)

    @property
    def success_rate(self) -> float:
        return self.successes / self.n if self.n else math.nan

    @property
    def ci95(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.n)

    @property
    def mean_stage(self) -> float:
        return float(np.mean([e["max_stage"] for e in self.episodes])) if self.episodes else math.nan

    @property
    def lengths(self) -> list[int]:
        return [int(e["steps"]) for e in self.episodes]

    @property
    def failures(self) -> dict[int, str]:
        """Episodes whose policy failed (raised, NaN, wrong shape): index -> reason."""
        return {int(e["index"]): e["error"] for e in self.episodes if e["error"]}

    def to_dict(self) -> dict[str, Any]:
        lo, hi = self.ci95
        lengths = self.lengths
        return {
            "policy": self.policy, "env_id": self.env_id, "horizon": self.horizon, "seed": self.seed,
            "n_episodes": self.n, "successes": self.successes, "success_rate": self.success_rate,
            "success_ci95": [lo, hi], "mean_stage": self.mean_stage,
            "mean_length": float(np.mean(lengths)) if lengths else math.nan,
            "lengths": lengths, "policy_errors": len(self.failures), "wall_s": self.wall_s,
            "env_steps": self.env_steps, "record": self.record, "episodes": self.episodes, **self.extra,
        }

    def to_json(self, **kwargs: Any) -> str:
        return json.dumps(self.to_dict(), **kwargs)


def policy_env(policy: Any) -> tuple[dict[str, Any] | None, int | None]:
    """``(env_args, horizon)`` a policy carries: attributes ``env_args`` / ``rollout_horizon``
    (or ``horizon``), or the same keys in a ``metadata`` dict, or in ``policy`` itself when it is
    a policy's metadata (:func:`dq_policies.registry.policy_metadata`); ``None`` where absent."""
    if isinstance(policy, dict):
        policy, meta = None, policy
    else:
        meta = getattr(policy, "metadata", None)
        meta = meta if isinstance(meta, dict) else {}
    env_args = getattr(policy, "env_args", None) or meta.get("env_args")
    if isinstance(env_args, str):
        env_args = json.loads(env_args)
    horizon = getattr(policy, "rollout_horizon", None) or getattr(policy, "horizon", None)
    horizon = horizon or meta.get("rollout_horizon") or meta.get("horizon")
    return (env_args if isinstance(env_args, dict) else None), (int(horizon) if horizon else None)


def _env_spec(policy: Any, opts: EvalOptions) -> EnvSpec:
    env_args, horizon = policy_env(policy)
    return opts.env_for(env_args or opts.env_args, horizon)


def episode_seeds(seed: int, i: int) -> tuple[int, int]:
    """``(reset seed, policy seed)`` of episode ``i`` of an evaluation with seed ``seed``."""
    return derive_seed(seed, _RESET_STREAM, i), derive_seed(seed, _POLICY_STREAM, i)


def eval_jobs(spec: str, env: EnvSpec, opts: EvalOptions) -> Callable[[int], EpisodeJob]:
    """Attempt ``i`` of an evaluation (the job factory of its one stream)."""
    record = "all" if opts.record is not None else "none"
    meta = (("policy_id", spec), ("sigma", float(opts.sigma)), ("eval_seed", int(opts.seed)))

    def make(i: int) -> EpisodeJob:
        return EpisodeJob(env, spec, *episode_seeds(opts.seed, i),
                          sigma=float(opts.sigma), record=record, end_on_success=True,
                          metadata=meta + (("episode", i),))
    return make


def evaluate(policy: str | Policy, options: EvalOptions = EvalOptions(),
             progress: Callable[[int, int], None] | None = None) -> EvalResult:
    """Evaluate ``policy`` (a spec, or an in-memory :class:`Policy`: in-process backend only)."""
    from dq_policies.registry import check_spec
    from dq_rollouts.backends import running
    from dq_rollouts.engine import Stream, run_streams

    t0 = time.perf_counter()
    if isinstance(policy, str):
        check_spec(policy)
        spec, obj, local = policy, options.policy_facts(policy), None
    else:
        spec, obj = str(getattr(policy, "policy_id", "policy")), policy
        local = {spec: policy}
    env = _env_spec(obj, options)
    stream = Stream("evaluate", eval_jobs(spec, env, options), options.episodes, "attempts",
                    batch=options.envs_per_worker)
    results: list[EpisodeResult] = []
    writer = None
    if options.record is not None:
        from dq_datasets.hdf5 import RobomimicWriter
        from dq_rollouts.worker import env_args

        out = Path(options.record)
        out.parent.mkdir(parents=True, exist_ok=True)
        writer = RobomimicWriter(out, env_args(env), mode="x")

    def on_result(_: Stream, res: EpisodeResult) -> None:
        results.append(res)
        if writer is not None and res.record is not None:
            writer.add_episode(res.record)
        if progress is not None:
            progress(len(results), options.episodes)

    try:
        with running(options.backend(policies=local, specs=[spec])) as backend:
            run_streams([stream], backend, on_result)
    finally:
        if writer is not None:
            writer.close()
    episodes = [r.summary() for r in results]
    for e in episodes:
        e.pop("stream")
    return EvalResult(spec, env.env_id, env.horizon, options.seed, episodes, time.perf_counter() - t0,
                      None if options.record is None else str(options.record), sum(r.steps for r in results))


def make_evaluator(episodes: int = 10, *, seed: int = 0, env_id: str | None = None, horizon: int | None = None,
                   env_args: dict[str, Any] | None = None) -> Callable[[Policy, int], dict[str, Any]]:
    """An evaluation callback for a trainer: ``evaluator(policy, epoch) -> dict`` with at least
    ``success_rate``, ``mean_stage``, ``episodes`` (and the rest of :meth:`EvalResult.to_dict`).

    The in-memory policy runs in this process; the seeds are the same at every epoch (the
    checkpoints of a run are compared on the same episodes). Use seeds other than the final
    evaluation's: never tune on evaluation seeds. ``env_args`` (the training set's) and
    ``horizon`` apply when the policy carries none (see :func:`policy_env`).
    """
    opts = EvalOptions(episodes=episodes, seed=seed, env_id=env_id, horizon=horizon, env_args=env_args)

    def evaluator(policy: Policy, epoch: int) -> dict[str, Any]:
        out = evaluate(policy, opts).to_dict()
        out["epoch"] = int(epoch)
        return out
    return evaluator
