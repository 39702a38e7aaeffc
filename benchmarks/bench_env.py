"""Steps/s of ``gym.make("DQ/Square-v0")`` vs a raw robosuite env with the same configuration,
and of the full recording stack (``RecordEpisodes(ActionNoise(env))`` writing robomimic HDF5).

Same actions, same process, after warm-up (numba compiles on first use), batches interleaved so
machine noise hits both alike. Prints the absolute figures, the ratio, and the machine.

    .venv/bin/python benchmarks/bench_env.py [--steps 400] [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import CPU_SECONDS, interleaved, interleaved_rounds, machine  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    parser.add_argument("--steps", type=int, default=400, help="steps per batch (one episode)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved batches per candidate")
    args = parser.parse_args()

    import gymnasium as gym
    import robosuite

    import dq_envs  # noqa: F401
    from dq_envs.robosuite_env import RobosuiteEnv
    from dq_datasets.hdf5 import RobomimicWriter
    from dq_wrappers import ActionNoise, RecordEpisodes

    dq = gym.make("DQ/Square-v0", max_episode_steps=args.steps)
    tmp = tempfile.TemporaryDirectory()
    rec = RecordEpisodes(ActionNoise(gym.make("DQ/Square-v0", max_episode_steps=args.steps), sigma=0.05))
    writer = RobomimicWriter(Path(tmp.name) / "bench.hdf5", rec.env_args)
    rec.sink = writer
    dq_raw = dq.unwrapped
    if not isinstance(dq_raw, RobosuiteEnv):
        raise TypeError(f"DQ/Square-v0 is not a RobosuiteEnv: {dq_raw!r}")
    raw = robosuite.make(**dq_raw.env_metadata()["env_kwargs"])
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, 7))

    def run_dq() -> int:
        dq.reset(seed=0)
        for a in actions:
            dq.step(a)
        return len(actions)

    def run_raw() -> int:
        raw.reset()
        for a in actions:
            raw.step(a)
        return len(actions)

    def run_rec() -> int:
        rec.reset(seed=0)
        for a in actions:
            rec.step(a)  # truncation at the horizon hands the episode to the HDF5 writer
        return len(actions)

    runs = {"raw robosuite": run_raw, "DQ/Square-v0": run_dq, "DQ+noise+record->HDF5": run_rec}
    interleaved(runs, rounds=1)  # warm-up
    CPU_SECONDS.clear()
    per_round = interleaved_rounds(runs, rounds=args.rounds)
    writer.close()
    rates = {k: sum(n for n, _ in r) / sum(t for _, t in r) for k, r in per_round.items()}
    raw_rounds = [n / t for n, t in per_round["raw robosuite"]]
    print(f"machine: {machine()}; load average at start {os.getloadavg()[0]:.2f}")
    print(f"{args.rounds} interleaved rounds of {args.steps} steps each")
    for name, rate in rates.items():
        print(f"{name:>22}: {rate:8.1f} steps/s")
    for name in ("DQ/Square-v0", "DQ+noise+record->HDF5"):
        ratios = [n / t / raw for (n, t), raw in zip(per_round[name], raw_rounds)]
        print(f"ratio {name}/raw: pooled {rates[name] / rates['raw robosuite']:.3f}, "
              f"median of rounds {np.median(ratios):.3f} (range {min(ratios):.2f}-{max(ratios):.2f}) "
              f"(target >= 0.95); by CPU time {CPU_SECONDS['raw robosuite'] / CPU_SECONDS[name]:.3f}")
    tmp.cleanup()


if __name__ == "__main__":
    main()
