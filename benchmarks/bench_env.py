"""Control steps/s per env: DQ's fast path, robosuite's own step, and bare MuJoCo (the limit).

For each task, one action sequence (uniform random by default; ``--actions operator`` replays a
scripted okay-tier operator's attempt on Square) is stepped by:

* ``robosuite``: a raw ``robosuite.make`` env with the suite's configuration (``env.step``);
* ``DQ fast``: ``gym.make("DQ/<task>-v0")`` on its default (fast) path, observations and info included;
* ``DQ robosuite path``: the same env with ``fast=False``;
* ``bare mj_step x N``: ``mujoco.mj_step`` N times per control step (N substeps per control step),
  replaying the ``data.ctrl`` sequence the controller produced for these actions from the same
  start state: the same physics with no controller and no Python layers, the limit.

Batches are interleaved over rounds (these machines are noisy); the script prints steps/s, the
fast path's ratio to robosuite (pooled and the median of per-round ratios), how far it is from
the bare limit, and the recording stack (``RecordEpisodes(ActionNoise(env))`` writing HDF5).

    .venv/bin/python benchmarks/bench_env.py [--tasks Square,Lift,Can] [--steps 300] [--rounds 3]
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import CPU_SECONDS, interleaved_rounds, machine  # noqa: E402


def _operator_actions(steps: int, seed: int) -> np.ndarray:
    import gymnasium as gym

    from dq_envs.operators.profiles import sample_operator
    from dq_envs.operators.square_expert import SquareExpert

    env = gym.make("DQ/Square-v0", max_episode_steps=steps + 1)
    env.reset(seed=seed)
    rs = env.unwrapped.robosuite_env  # pyright: ignore[reportAttributeAccessIssue]
    expert = SquareExpert(rs, sample_operator("okay", seed), np.random.default_rng(seed))
    expert.reset()
    actions = []
    for _ in range(steps):
        a = expert.act()
        actions.append(a)
        env.step(a)
    env.close()
    return np.array(actions)


def bench_task(task: str, actions: np.ndarray, rounds: int, record: bool) -> dict[str, Any]:
    import gymnasium as gym
    import mujoco
    import robosuite

    import dq_envs  # noqa: F401
    from dq_datasets.hdf5 import RobomimicWriter
    from dq_envs.robosuite_env import RobosuiteEnv
    from dq_wrappers import ActionNoise, RecordEpisodes

    horizon = len(actions) + 1
    fast_env = gym.make(f"DQ/{task}-v0", max_episode_steps=horizon)
    slow_env = gym.make(f"DQ/{task}-v0", max_episode_steps=horizon, fast=False)
    fast_raw = fast_env.unwrapped
    if not isinstance(fast_raw, RobosuiteEnv) or not fast_raw.fast:
        raise SystemExit(f"DQ/{task}-v0 does not run on the fast path here")
    raw = robosuite.make(**fast_raw.env_metadata()["env_kwargs"])

    # The ctrl sequence the controller produces for these actions, recorded on robosuite's path
    # (states are bit-equal on both paths), for the bare-physics replay.
    m, d = fast_raw.sim.model._model, fast_raw.sim.data._data
    slow_raw = slow_env.unwrapped
    assert isinstance(slow_raw, RobosuiteEnv)
    slow_raw.reset(seed=0)
    placement_seed = fast_raw.reset(seed=0)[1]["placement_seed"]
    start = fast_raw.get_state()
    sim = slow_raw.sim
    n_sub = int(round(fast_raw.robosuite_env.control_timestep / fast_raw.robosuite_env.model_timestep))
    ctrls: list[np.ndarray] = []
    step2 = sim.step2

    def recording_step2() -> None:
        ctrls.append(np.array(sim.data.ctrl))
        step2()

    sim.step2 = recording_step2
    try:
        for a in actions:
            slow_raw.step(a)
    finally:
        del sim.step2
    ctrl_seq = np.array(ctrls)
    assert len(ctrl_seq) == len(actions) * n_sub

    def run_fast() -> int:
        fast_env.reset(seed=0)
        for a in actions:
            fast_env.step(a)
        return len(actions)

    def run_slow() -> int:
        slow_env.reset(seed=0)
        for a in actions:
            slow_env.step(a)
        return len(actions)

    def run_raw() -> int:
        # The placement DQ's reset(seed=0) gives (robosuite draws it from env.rng): the same episode.
        raw.rng.bit_generator.state = np.random.default_rng(placement_seed).bit_generator.state
        raw.reset()
        for a in actions:
            raw.step(a)
        return len(actions)

    mj_step = mujoco.mj_step  # pyright: ignore[reportAttributeAccessIssue]

    def run_bare() -> int:
        fast_raw.reset_to(start)
        ctrl = d.ctrl
        for c in ctrl_seq:
            ctrl[:] = c
            mj_step(m, d)
        return len(actions)

    runs = {"robosuite": run_raw, "DQ fast": run_fast, "DQ robosuite path": run_slow, f"bare mj_step x {n_sub}": run_bare}
    tmp = None
    writer = None
    if record:
        tmp = tempfile.TemporaryDirectory()
        rec = RecordEpisodes(ActionNoise(gym.make(f"DQ/{task}-v0", max_episode_steps=len(actions)), sigma=0.05))
        writer = RobomimicWriter(Path(tmp.name) / "bench.hdf5", rec.env_args)
        rec.sink = writer

        def run_rec() -> int:
            rec.reset(seed=0)
            for a in actions:
                rec.step(a)
            return len(actions)

        runs["DQ fast+noise+record->HDF5"] = run_rec
    interleaved_rounds(runs, rounds=1)  # warm-up (numba loads its cache, robosuite its kernels)
    CPU_SECONDS.clear()
    per_round = interleaved_rounds(runs, rounds=rounds)
    if writer is not None:
        writer.close()
    if tmp is not None:
        tmp.cleanup()
    for env in (fast_env, slow_env):
        env.close()
    rates = {k: sum(n for n, _ in r) / sum(t for _, t in r) for k, r in per_round.items()}

    def ratios(a: str, b: str) -> list[float]:
        return [(n1 / t1) / (n2 / t2) for (n1, t1), (n2, t2) in zip(per_round[a], per_round[b])]

    bare = f"bare mj_step x {n_sub}"
    return {
        "task": task,
        "steps": len(actions),
        "rounds": rounds,
        "steps_per_s": rates,
        "cpu_s": dict(CPU_SECONDS),
        "fast_vs_robosuite_pooled": rates["DQ fast"] / rates["robosuite"],
        "fast_vs_robosuite_rounds": ratios("DQ fast", "robosuite"),
        "bare_vs_fast_pooled": rates[bare] / rates["DQ fast"],
        "bare_vs_fast_rounds": ratios(bare, "DQ fast"),
        "fast_vs_dq_robosuite_path_pooled": rates["DQ fast"] / rates["DQ robosuite path"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    parser.add_argument("--tasks", default="Square,Lift,Can", help="comma-separated suite tasks")
    parser.add_argument("--steps", type=int, default=300, help="control steps per batch (one episode)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved batches per candidate")
    parser.add_argument("--actions", choices=("random", "operator"), default="random",
                        help="uniform random actions, or a scripted okay-tier operator's attempt (Square only)")
    parser.add_argument("--record", action="store_true", help="also time the recording stack")
    parser.add_argument("--json", type=Path, help="write the figures here as JSON")
    args = parser.parse_args()

    print(f"machine: {machine()}; load average at start {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results = []
    for task in args.tasks.split(","):
        if args.actions == "operator":
            if task != "Square":
                raise SystemExit("--actions operator: the scripted operators are Square's")
            actions = _operator_actions(args.steps, seed=3)
        else:
            actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, 7))
        res = bench_task(task, actions, args.rounds, args.record)
        results.append(res)
        print(f"\n{task}: {args.rounds} interleaved rounds of {args.steps} {args.actions} actions")
        for name, rate in res["steps_per_s"].items():
            print(f"  {name:>28}: {rate:8.1f} steps/s  (CPU {res['cpu_s'][name]:.2f} s)")
        r = res["fast_vs_robosuite_rounds"]
        print(f"  fast / robosuite: pooled {res['fast_vs_robosuite_pooled']:.2f}x, median of rounds "
              f"{np.median(r):.2f}x (range {min(r):.2f}-{max(r):.2f}) (target >= 3)")
        b = res["bare_vs_fast_rounds"]
        print(f"  bare limit / fast: pooled {res['bare_vs_fast_pooled']:.2f}x, median of rounds {np.median(b):.2f}x "
              f"(target <= 1.5)")
        print(f"  fast / DQ on robosuite's step: {res['fast_vs_dq_robosuite_path_pooled']:.2f}x")
    print(f"load average at end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        args.json.write_text(json.dumps({"machine": machine(), "actions": args.actions, "results": results}, indent=1))


if __name__ == "__main__":
    main()
