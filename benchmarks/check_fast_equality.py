"""The fast path against robosuite's own step, at full size: every env, 20 reset seeds, 500 steps.

Action sources: uniform random actions (every env), a scripted operator of a random tier
(Square), and a trained policy checkpoint (``--checkpoint``, an env whose keys it reads). Both
paths get the same actions, chosen from the robosuite-path env's observations; the MuJoCo state,
every observation key, reward, success and rubric stage are compared after every step. Prints the
worst absolute difference per quantity (0 = bit-equal), the first difference if any, and the
successes on each path; exits 1 if anything differs.

    .venv/bin/python benchmarks/check_fast_equality.py [--seeds 20] [--steps 500] [--checkpoint PATH]
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine  # noqa: E402

TIERS = ("better", "okay", "worse")


def operator_source(seed: int) -> Any:
    from dq_envs.operators.profiles import sample_operator
    from dq_envs.operators.square_expert import SquareExpert

    state: dict[str, Any] = {}

    def act(env: Any, obs: dict[str, np.ndarray], t: int) -> np.ndarray:
        if t == 0:
            tier = TIERS[seed % len(TIERS)]
            state["expert"] = SquareExpert(env.robosuite_env, sample_operator(tier, seed), np.random.default_rng(seed))
            state["expert"].reset()
        return state["expert"].act()

    return act


def policy_source(checkpoint: Path) -> Any:
    from dq_policies.checkpoint import load_checkpoint_policy

    policy = load_checkpoint_policy(checkpoint)

    def make(seed: int) -> Any:
        def act(env: Any, obs: dict[str, np.ndarray], t: int) -> np.ndarray:
            if t == 0:
                policy.reset(seed=seed, env=env)
            return policy.act(obs)

        return act

    return make


def main() -> None:
    from dq_envs import TASKS
    from dq_envs.fast.equality import compare, random_actions

    parser = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--checkpoint", type=Path, help="a policy checkpoint for the policy-action runs (Square)")
    parser.add_argument("--json", type=Path, help="write the results here as JSON")
    args = parser.parse_args()

    print(f"machine: {machine()}; load average at start {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    runs: list[tuple[str, str, Any]] = [(task, "random", random_actions) for task in args.tasks.split(",")]
    if "Square" in args.tasks.split(","):
        runs.append(("Square", "operator", operator_source))
        if args.checkpoint:
            runs.append(("Square", "policy", policy_source(args.checkpoint)))
    report = []
    failed = False
    for task, name, source in runs:
        t0 = time.perf_counter()
        res = compare(task, seeds=range(args.seeds), steps=args.steps, source=source)
        wall = time.perf_counter() - t0
        failed |= not res.equal
        worst = ", ".join(f"{k} {v:.3g}" for k, v in sorted(res.worst.items()))
        print(f"{task:>6} {name:>8}: {res.episodes} episodes, {res.steps} steps, "
              f"{'bit-equal' if res.equal else 'DIFFERENT: ' + str(res.first_difference)}; "
              f"successes robosuite {res.successes[0]} / fast {res.successes[1]}; {wall:.0f} s")
        print(f"{'':>16} worst |diff|: {worst}")
        report.append({"task": task, "actions": name, "episodes": res.episodes, "steps": res.steps,
                       "equal": res.equal, "first_difference": res.first_difference, "worst": res.worst,
                       "successes": list(res.successes), "wall_s": wall})
    print(f"load average at end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        args.json.write_text(json.dumps({"machine": machine(), "runs": report}, indent=1))
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
