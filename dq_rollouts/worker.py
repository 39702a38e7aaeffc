"""The worker side of every backend: :func:`run_group` runs a group of :class:`EpisodeJob` s.

A group of one job is :func:`run_episode`. A larger group (jobs of one stream with the same env,
policy, noise and recording) runs in lock step: one env per job, one ``policy.act_batch`` call
per step for all of them, when the policy's ``max_batch`` allows it (else one job after the
other). Row ``i`` draws its randomness from its own policy seed only, and a finished episode's
row keeps being fed its last observation until the group ends, so an episode's result depends
on its job and on the size of its group, never on the other episodes' values.

A worker process keeps a few envs (creating one costs about a second) and the policies it has
loaded, keyed by spec, across jobs; both are reset per job, so what ran before in the process
does not change a result. The wrapper stack per job is ``RecordEpisodes(ActionNoise(env))``
(``RecordEpisodes`` outermost, so the clean action is the label), without the parts a job does
not ask for. Policies run with one torch thread (:func:`one_torch_thread`): a worker is one of
several sharing the cores, and an in-process run shares them with the driver.

A policy that raises, returns NaN/Inf or an action of the wrong shape fails that episode with
the reason in :attr:`EpisodeResult.error`; nothing is recorded for it.
"""

from __future__ import annotations

import json
import sys
import time
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dq_policies.protocol import Policy, PolicyError
from dq_rollouts.jobs import EnvSpec, EpisodeJob, EpisodeResult, Job, RenderJob, RenderResult, Result

__all__ = ["MAX_ENVS", "cached_policy", "check_policies", "env_args", "make_env", "one_torch_thread", "run_episode", "run_group",
           "run_groups"]

MAX_ENVS = 2  # envs kept per process beyond those of the largest group (each holds a MuJoCo model, tens of MB)
_ENVS: OrderedDict[tuple[EnvSpec, int], Any] = OrderedDict()
_POLICIES: dict[str, tuple[tuple[int, int, int] | None, Policy]] = {}


@contextmanager
def one_torch_thread() -> Iterator[None]:
    """Run the block with one torch intra-op thread (restored after), if torch is loaded."""
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def make_env(spec: EnvSpec, slot: int = 0) -> Any:
    """The process's env number ``slot`` for ``spec`` (a group of ``k`` jobs uses slots
    ``0 .. k-1``); built on first use, least recently used closed past ``MAX_ENVS`` + ``slot``."""
    key = (spec, int(slot))
    if key in _ENVS:
        _ENVS.move_to_end(key)
        return _ENVS[key]
    import gymnasium as gym

    import dq_envs  # noqa: F401  (registers DQ/*)

    kwargs: dict[str, Any] = {"max_episode_steps": spec.horizon}
    if spec.env_kwargs_json is not None:
        kwargs["env_kwargs"] = json.loads(spec.env_kwargs_json)
    if spec.cameras:
        kwargs.update(cameras=spec.cameras, camera_size=spec.camera_size)
    env = gym.make(spec.env_id, **kwargs)
    _ENVS[key] = env
    while len(_ENVS) > MAX_ENVS + int(slot):
        _, old = _ENVS.popitem(last=False)
        old.close()
    return env


def env_args(spec: EnvSpec) -> dict[str, Any]:
    """The robomimic ``env_args`` the env of ``spec`` records (what a written file stores), without
    building it for the suite's envs (:func:`dq_envs.robosuite_env.recorded_env_args`); another
    registered env is built once here (:func:`make_env`)."""
    import gymnasium as gym

    import dq_envs  # noqa: F401  (registers DQ/*)
    from dq_envs.cameras import CameraSpec
    from dq_envs.robosuite_env import RobosuiteEnv, recorded_env_args

    registered = gym.spec(spec.env_id)
    if registered.entry_point not in (RobosuiteEnv, "dq_envs.robosuite_env:RobosuiteEnv"):
        return make_env(spec).unwrapped.env_metadata()
    kwargs = dict(registered.kwargs)
    env_kwargs = None if spec.env_kwargs_json is None else json.loads(spec.env_kwargs_json)
    cameras = CameraSpec.parse(spec.cameras or None, spec.camera_size, bool(kwargs.get("camera_depth", False)))
    return recorded_env_args(kwargs.get("task", "Square"), env_kwargs, cameras)


def _checked_protocol(policy: Any, spec: str) -> Policy:
    if not isinstance(policy, Policy):
        missing = [m for m in ("policy_id", "max_batch", "reset", "act", "act_batch", "done", "episode_info")
                   if not hasattr(policy, m)]
        raise PolicyError(f"policy {spec!r} ({type(policy).__name__}) lacks {missing} of the policy protocol: "
                          "subclass dq_policies.Policy, which gives max_batch, done and episode_info defaults")
    return policy


def _file_version(spec: str) -> tuple[int, int, int] | None:
    """The file a spec reads, as (inode, size, mtime): a checkpoint rewritten at the same path
    (a training run's ``last``) is a new policy."""
    from dq_policies.registry import spec_path

    path = spec_path(spec)
    try:
        st = path.stat() if path is not None else None
    except OSError:
        return None
    return None if st is None else (st.st_ino, st.st_size, st.st_mtime_ns)


def cached_policy(spec: str) -> Policy:
    """The policy ``spec`` names, loaded once per process (and again when its file changed)."""
    version = _file_version(spec)
    cached = _POLICIES.get(spec)
    if cached is None or cached[0] != version:
        from dq_policies.registry import load_policy

        _POLICIES[spec] = (version, _checked_protocol(load_policy(spec), spec))
    return _POLICIES[spec][1]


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


def _checked_action(policy: Policy, obs: Any, shape: tuple[int, ...],
                    batched: bool = False) -> tuple[np.ndarray | None, str | None]:
    """The policy's action(s), or ``None`` and why (raised, wrong shape; non-finite when single)."""
    try:
        action = np.asarray(policy.act_batch(obs) if batched else policy.act(obs), dtype=np.float64)
    except Exception as exc:  # noqa: BLE001 - a failing policy fails its episode, not the run
        return None, f"policy raised {type(exc).__name__}: {exc}"
    if action.shape != shape:
        return None, f"policy returned an action of shape {action.shape}, expected {shape}"
    if not batched and not np.all(np.isfinite(action)):
        return None, f"policy returned a non-finite action {action.tolist()}"
    return action, None


def run_episode(job: EpisodeJob, policy: Policy | None = None) -> EpisodeResult:
    """Run ``job`` (with ``policy`` instead of loading ``job.policy`` when given): a group of one."""
    result = run_group([job], policy)[0]
    assert isinstance(result, EpisodeResult)
    return result


def run_group(jobs: Sequence[Job], policy: Policy | None = None) -> list[Result]:
    """Run ``jobs`` (one stream's, sharing env, policy, noise and recording) in lock step when the
    policy's ``max_batch`` allows, else one after the other; results in the jobs' order.
    :class:`~dq_rollouts.jobs.RenderJob` s render one after the other
    (:func:`render_demo`)."""
    if not jobs:
        return []
    if any(isinstance(job, RenderJob) for job in jobs):
        return [render_demo(job) for job in jobs if isinstance(job, RenderJob)]
    jobs = [job for job in jobs if isinstance(job, EpisodeJob)]
    with one_torch_thread():
        pol = _checked_protocol(policy, jobs[0].policy) if policy is not None else cached_policy(jobs[0].policy)
        limit = pol.max_batch
        if len(jobs) == 1 or (limit is not None and limit < len(jobs)):
            return [_run_one(job, pol) for job in jobs]
        return list(_run_lock_step(jobs, pol))


def run_groups(groups: Sequence[Sequence[Job]]) -> list[Result]:
    """:func:`run_group` on each group, one after the other: one remote task carrying several
    groups gives the results those groups give one task each."""
    return [res for group in groups for res in run_group(group)]


@dataclass
class _Episode:
    """One row of a lock-step group: its wrappers, last observation and running result."""

    job: EpisodeJob
    base: Any
    outer: Any
    rec: Any
    obs: Any = None
    steps: int = 0
    success: bool = False
    max_stage: int = 0
    error: str | None = None
    done: bool = False
    record: Any = None
    info: dict[str, Any] = field(default_factory=dict)


def _wrapped(job: EpisodeJob, slot: int) -> _Episode:
    from dq_wrappers import ActionNoise, RecordEpisodes

    base = make_env(job.env, slot)
    env = ActionNoise(base, sigma=job.sigma) if job.sigma > 0 else base
    rec = RecordEpisodes(env, metadata=dict(job.metadata)) if job.record != "none" else None
    return _Episode(job, base, rec if rec is not None else env, rec)


def _finish(ep: _Episode) -> None:
    """End ``ep``'s recording: keep the record if the job asks for it and the episode qualifies."""
    if ep.rec is None:
        return
    ep.rec.end_episode()  # a no-op if the horizon already ended it
    record = ep.rec.episodes.pop() if ep.rec.episodes else None
    ep.rec.episodes.clear()
    if ep.error is not None or (ep.job.record == "success" and not ep.success):
        record = None
    ep.record = record


def _step(ep: _Episode, action: np.ndarray) -> None:
    ep.obs, _, terminated, truncated, info = ep.outer.step(action)
    ep.steps += 1
    ep.success = bool(info.get("is_success", False))
    ep.max_stage = max(ep.max_stage, int(info.get("task_stage", 0)))
    ep.done = terminated or truncated or (ep.job.end_on_success and ep.success)


def _result(ep: _Episode, wall_s: float, cpu_s: float) -> EpisodeResult:
    return EpisodeResult(ep.job, ep.success and ep.error is None, ep.steps, ep.max_stage, ep.error, ep.record,
                         wall_s, ep.info, cpu_s)


def _run_one(job: EpisodeJob, policy: Policy) -> EpisodeResult:
    t0, c0 = time.perf_counter(), time.process_time()
    ep = _wrapped(job, 0)
    ep.obs, info = ep.outer.reset(seed=job.reset_seed)
    ep.max_stage = int(info.get("task_stage", 0))
    try:
        policy.reset(seed=job.policy_seed, env=ep.base.unwrapped, n=1)
    except Exception as exc:  # noqa: BLE001
        ep.error = f"policy reset raised {type(exc).__name__}: {exc}"
    shape = tuple(ep.base.action_space.shape)
    while ep.error is None and not ep.done:
        action, ep.error = _checked_action(policy, ep.obs, shape)
        if action is None:
            break
        _step(ep, action)
        ep.done = ep.done or bool(policy.done)
    _finish(ep)
    if ep.error is None:
        ep.info = dict(policy.episode_info())
        if ep.record is not None and ep.success:
            ep.record.metadata.update(ep.info)
    return _result(ep, time.perf_counter() - t0, time.process_time() - c0)


def _run_lock_step(jobs: list[EpisodeJob], policy: Policy) -> list[EpisodeResult]:
    t0, c0 = time.perf_counter(), time.process_time()
    eps = [_wrapped(job, slot) for slot, job in enumerate(jobs)]
    for ep in eps:
        ep.obs, info = ep.outer.reset(seed=ep.job.reset_seed)
        ep.max_stage = int(info.get("task_stage", 0))
    n = len(eps)
    try:
        policy.reset(seed=[ep.job.policy_seed for ep in eps], env=eps[0].base.unwrapped, n=n)
    except Exception as exc:  # noqa: BLE001
        for ep in eps:
            ep.error = f"policy reset raised {type(exc).__name__}: {exc}"
    shape = (n, *eps[0].base.action_space.shape)
    while any(ep.error is None and not ep.done for ep in eps):
        obs = {k: np.stack([np.asarray(ep.obs[k]) for ep in eps]) for k in eps[0].obs}
        actions, error = _checked_action(policy, obs, shape, batched=True)
        for i, ep in enumerate(eps):
            if ep.error is not None or ep.done:
                continue
            if actions is None:
                ep.error = error
            elif not np.all(np.isfinite(actions[i])):
                ep.error = f"policy returned a non-finite action {actions[i].tolist()}"
            else:
                _step(ep, actions[i])
    for ep in eps:
        _finish(ep)
    wall, cpu = (time.perf_counter() - t0) / n, (time.process_time() - c0) / n
    return [_result(ep, wall, cpu) for ep in eps]


def render_demo(job: RenderJob) -> RenderResult:
    """The worker side: the frames of ``job.demo`` (``T + 1`` per camera key), or why not."""
    from dq_datasets.protocol import open_reader
    from dq_errors import DQError
    from dq_rollouts.frames import frames_at

    t0 = time.perf_counter()
    try:
        with open_reader(job.source) as r:
            states = r.array(job.demo, "states")
            last_action = r.array(job.demo, "actions")[-1]
            model = r.model_file(job.demo)
        env = make_env(job.env).unwrapped
        steps = int(states.shape[0])
        at = frames_at(env, states, model)
        env.reset_to(states[-1])
        obs, *_ = env.step(last_action)
        frames = {k: np.concatenate([v, obs[k][None]]) for k, v in at.items()}
    except DQError as exc:
        return RenderResult(job, error=f"{type(exc).__name__}: {exc}", wall_s=time.perf_counter() - t0)
    return RenderResult(job, frames, steps, None, time.perf_counter() - t0)
