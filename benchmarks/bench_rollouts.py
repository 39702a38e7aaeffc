"""Rollout throughput of the engine (dq_rollouts) vs raw robosuite stepping, same run.

Candidates: raw ``robosuite.make(...)`` stepping in this process (the baseline a user would
write by hand), the engine in process (1 worker), with 2 local worker processes, and on a local
2-CPU Ray cluster. The engine runs ``random``-policy episodes of a fixed horizon (a learned
policy's forward pass would add the same cost to the raw loop); each backend is warmed up
(processes spawned, envs built, numba compiled) before its timed plan.

    .venv/bin/python benchmarks/bench_rollouts.py [--episodes 8] [--horizon 200] [--no-ray]

Targets (issues 10 and 12): engine >= 0.8x raw per worker; 2 workers >= 1.7x of 1; Ray >= 0.85x
of local processes at the same CPU count.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine


def _plan(episodes: int, horizon: int, seed: int):
    from dq_rollouts import EnvSpec, EpisodeJob, Stream

    env = EnvSpec("DQ/Square-v0", horizon)
    return [Stream("bench", lambda i: EpisodeJob(env, "random", seed * 1000 + i, i), episodes, "attempts")]


def engine_rate(backend, episodes: int, horizon: int) -> tuple[float, float]:
    """(steps/s, seconds) of a timed plan on ``backend``, after a warm-up plan."""
    from dq_rollouts import run_streams

    steps: list[int] = []
    run_streams(_plan(max(2, backend.capacity), horizon, 1), backend, lambda s, r: None)  # warm-up
    t0 = time.perf_counter()
    run_streams(_plan(episodes, horizon, 2), backend, lambda s, r: steps.append(r.steps))
    dt = time.perf_counter() - t0
    return sum(steps) / dt, dt


def raw_rate(episodes: int, horizon: int) -> float:
    import gymnasium as gym
    import robosuite

    import dq_envs  # noqa: F401

    dq: Any = gym.make("DQ/Square-v0").unwrapped
    kwargs = dq.env_metadata()["env_kwargs"]
    raw = robosuite.make(**kwargs)
    rng = np.random.default_rng(0)
    raw.reset()
    for _ in range(20):  # warm-up
        raw.step(rng.uniform(-1, 1, 7))
    t0 = time.perf_counter()
    for _ in range(episodes):
        raw.reset()
        for _ in range(horizon):
            raw.step(rng.uniform(-1, 1, 7))
    return episodes * horizon / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--horizon", type=int, default=200)
    p.add_argument("--no-ray", action="store_true")
    args = p.parse_args()
    from dq_rollouts import InProcessBackend, ProcessBackend

    load0 = os.getloadavg()[0]
    rates: dict[str, float] = {}
    rates["raw robosuite (1 process)"] = raw_rate(args.episodes, args.horizon)
    with InProcessBackend() as b:
        rates["engine, in process"], _ = engine_rate(b, args.episodes, args.horizon)
    rates["raw robosuite again"] = raw_rate(args.episodes, args.horizon)
    with ProcessBackend(2) as b:
        rates["engine, 2 local processes"], _ = engine_rate(b, args.episodes, args.horizon)
    if not args.no_ray:
        import ray

        from dq_rollouts.ray_backend import RayBackend

        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, _node_ip_address="127.0.0.1")
        b = RayBackend("auto")
        rates["engine, Ray (local 2-CPU cluster)"], _ = engine_rate(b, args.episodes, args.horizon)
        b.close()
        ray.shutdown()
    raw = (rates["raw robosuite (1 process)"] + rates["raw robosuite again"]) / 2
    print(f"machine: {machine()}; load average {load0:.2f} at start, {os.getloadavg()[0]:.2f} at end")
    print(f"{args.episodes} episodes x {args.horizon} steps per timed plan (random policy, DQ/Square-v0)")
    for name, rate in rates.items():
        print(f"{name:>36}: {rate:8.1f} steps/s")
    one, two = rates["engine, in process"], rates["engine, 2 local processes"]
    print(f"engine in process / raw: {one / raw:.3f} (target >= 0.8)")
    print(f"2 local processes / 1: {two / one:.3f} (target >= 1.7; needs 2 idle cores)")
    if "engine, Ray (local 2-CPU cluster)" in rates:
        print(f"Ray / 2 local processes: {rates['engine, Ray (local 2-CPU cluster)'] / two:.3f} (target >= 0.85)")


if __name__ == "__main__":
    main()
