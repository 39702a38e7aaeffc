"""The worker side of every backend: :func:`run_episode` runs one :class:`EpisodeJob`.

A worker process keeps a few envs (creating one costs about a second) and the policies it has
loaded, keyed by spec, across jobs; both are reset per job, so what ran before in the process
does not change a result. The wrapper stack per job is ``RecordEpisodes(ActionNoise(env))``
(``RecordEpisodes`` outermost, so the clean action is the label), without the parts a job does
not ask for.

A policy that raises, returns NaN/Inf or an action of the wrong shape fails that episode with
the reason in :attr:`EpisodeResult.error`; nothing is recorded for it.
"""

from __future__ import annotations

import json
import time
from collections import OrderedDict
from typing import Any

import numpy as np

from dq_policies.protocol import Policy
from dq_rollouts.jobs import EnvSpec, EpisodeJob, EpisodeResult

__all__ = ["MAX_ENVS", "cached_policy", "check_policies", "make_env", "run_episode"]

MAX_ENVS = 2  # envs kept per process (each holds a MuJoCo model, tens of MB)
_ENVS: OrderedDict[EnvSpec, Any] = OrderedDict()
_POLICIES: dict[str, Policy] = {}


def make_env(spec: EnvSpec) -> Any:
    """The process's env for ``spec`` (built on first use; least recently used closed past MAX_ENVS)."""
    if spec in _ENVS:
        _ENVS.move_to_end(spec)
        return _ENVS[spec]
    import gymnasium as gym

    import dq_envs  # noqa: F401  (registers DQ/*)

    kwargs: dict[str, Any] = {"max_episode_steps": spec.horizon}
    if spec.env_kwargs_json is not None:
        kwargs["env_kwargs"] = json.loads(spec.env_kwargs_json)
    env = gym.make(spec.env_id, **kwargs)
    _ENVS[spec] = env
    while len(_ENVS) > MAX_ENVS:
        _, old = _ENVS.popitem(last=False)
        old.close()
    return env


def cached_policy(spec: str) -> Policy:
    if spec not in _POLICIES:
        from dq_policies.registry import load_policy

        _POLICIES[spec] = load_policy(spec)
    return _POLICIES[spec]


def check_policies(specs: list[str]) -> dict[str, str | None]:
    """Load each spec here (a worker's preflight): ``{spec: None | error message}``."""
    out: dict[str, str | None] = {}
    for spec in specs:
        try:
            cached_policy(spec)
            out[spec] = None
        except Exception as exc:  # noqa: BLE001 - reported to the driver, which raises a typed error
            out[spec] = f"{type(exc).__name__}: {exc}"
    return out


def _checked_action(policy: Policy, obs: Any, shape: tuple[int, ...]) -> tuple[np.ndarray | None, str | None]:
    try:
        action = np.asarray(policy.act(obs), dtype=np.float64)
    except Exception as exc:  # noqa: BLE001 - a failing policy fails its episode, not the run
        return None, f"policy raised {type(exc).__name__}: {exc}"
    if action.shape != shape:
        return None, f"policy returned an action of shape {action.shape}, expected {shape}"
    if not np.all(np.isfinite(action)):
        return None, f"policy returned a non-finite action {action.tolist()}"
    return action, None


def run_episode(job: EpisodeJob, policy: Policy | None = None) -> EpisodeResult:
    """Run ``job`` (with ``policy`` instead of loading ``job.policy`` when given)."""
    from dq_wrappers import ActionNoise, RecordEpisodes

    t0, c0 = time.perf_counter(), time.process_time()
    base = make_env(job.env)
    env = ActionNoise(base, sigma=job.sigma) if job.sigma > 0 else base
    rec = RecordEpisodes(env, metadata=dict(job.metadata)) if job.record != "none" else None
    outer = rec if rec is not None else env
    policy = policy if policy is not None else cached_policy(job.policy)
    obs, info = outer.reset(seed=job.reset_seed)
    max_stage = int(info.get("task_stage", 0))
    try:
        policy.reset(seed=job.policy_seed, env=base.unwrapped, n=1)
        error = None
    except Exception as exc:  # noqa: BLE001
        error = f"policy reset raised {type(exc).__name__}: {exc}"
    shape = tuple(base.action_space.shape)
    steps, success, done = 0, False, error is not None
    while not done:
        action, error = _checked_action(policy, obs, shape)
        if action is None:
            break
        obs, _, terminated, truncated, info = outer.step(action)
        steps += 1
        success = bool(info.get("is_success", False))
        max_stage = max(max_stage, int(info.get("task_stage", 0)))
        done = terminated or truncated or bool(getattr(policy, "done", False)) or (job.end_on_success and success)
    record = None
    if rec is not None:
        rec.end_episode()  # a no-op if the horizon already ended it
        record = rec.episodes.pop() if rec.episodes else None
        rec.episodes.clear()
        if error is not None or (job.record == "success" and not success):
            record = None
    extra: dict[str, Any] = {}
    episode_info = getattr(policy, "episode_info", None)
    if callable(episode_info) and error is None:
        info_out: Any = episode_info()
        extra = dict(info_out)
        if record is not None and success:
            record.metadata.update(extra)
    return EpisodeResult(job, success and error is None, steps, max_stage, error, record,
                         time.perf_counter() - t0, extra, time.process_time() - c0)
