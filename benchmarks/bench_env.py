"""Steps/s of ``gym.make("DQ/Square-v0")`` vs a raw robosuite env with the same configuration.

Same actions, same process, after warm-up (numba compiles on first use), batches interleaved so
machine noise hits both alike. Prints the absolute figures, the ratio, and the machine.

    .venv/bin/python benchmarks/bench_env.py [--steps 400] [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import interleaved, machine  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=400, help="steps per batch (one episode)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved batches per candidate")
    args = parser.parse_args()

    import gymnasium as gym
    import robosuite

    import dq_envs  # noqa: F401

    dq = gym.make("DQ/Square-v0", max_episode_steps=args.steps)
    raw = robosuite.make(**dq.unwrapped.env_metadata()["env_kwargs"])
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

    interleaved({"raw": run_raw, "dq": run_dq}, rounds=1)  # warm-up
    rates = interleaved({"raw robosuite": run_raw, "DQ/Square-v0": run_dq}, rounds=args.rounds)
    print(f"machine: {machine()}")
    for name, rate in rates.items():
        print(f"{name:>16}: {rate:8.1f} steps/s")
    ratio = rates["DQ/Square-v0"] / rates["raw robosuite"]
    print(f"ratio DQ/raw: {ratio:.3f} (target >= 0.95)")


if __name__ == "__main__":
    main()
