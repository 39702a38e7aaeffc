"""Measure the scripted Square expert and the operator tiers on the real simulator.

Prints, per tier, the success rate, mean episode length (steps until the expert is done with the
nut on the peg, or the step cap), mean action-change magnitude (mean ||a_{t+1} - a_t||), mean
count of gripper sign changes and mean grasp attempts.

    python benchmarks/bench_operators.py --seeds 100 --tiers expert
    python benchmarks/bench_operators.py --seeds 30 --tiers better okay worse --operators 5
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import json
import time

import numpy as np


def make_env(hard_reset: bool = False):  # noqa: ANN201 - robosuite type
    """A raw robosuite NutAssemblySquare with the suite's configuration."""
    import robosuite as suite
    from robosuite.controllers import load_composite_controller_config

    cfg = load_composite_controller_config(controller="BASIC", robot="Panda")
    return suite.make("NutAssemblySquare", robots="Panda", controller_configs=cfg,
                      has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False,
                      use_object_obs=True, control_freq=20, ignore_done=True,
                      reward_shaping=False, hard_reset=hard_reset)


def run_episode(env, expert, seed: int, cap: int) -> dict[str, float]:  # noqa: ANN001
    """One episode with placement ``seed``; ends when the expert is done and success holds."""
    env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
    env.reset()
    expert.reset()
    actions = []
    success = False
    for _ in range(cap):
        action = expert.act()
        actions.append(action)
        env.step(action)
        if expert.done and env._check_success():
            success = True
            break
    a = np.asarray(actions)
    return {
        "success": float(success),
        "length": float(len(a)),
        "action_change": float(np.linalg.norm(np.diff(a, axis=0), axis=1).mean()),
        "gripper_changes": float(np.count_nonzero(np.diff(np.sign(a[:, 6])))),
        "attempts": float(expert.grasp_attempts),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    parser.add_argument("--seeds", type=int, default=20,
                        help="episodes (placement seeds) per tier")
    parser.add_argument("--first-seed", type=int, default=0)
    tiers = ["expert", "proficient", "better", "okay", "worse"]
    parser.add_argument("--tiers", nargs="+", default=tiers, choices=tiers)
    parser.add_argument("--operators", type=int, default=5,
                        help="operators per tier; episodes cycle through them")
    parser.add_argument("--cap", type=int, default=0,
                        help="step cap (default 400 for the expert, 500 for operators)")
    parser.add_argument("--verbose", action="store_true", help="print every episode")
    parser.add_argument("--out", default="", help="also write one JSON line per episode here")
    args = parser.parse_args()

    from dq_envs.operators import EXPERT, SquareExpert, sample_operator

    env = make_env()
    out = open(args.out, "w", encoding="utf-8") if args.out else None  # noqa: SIM115
    for tier in args.tiers:
        cap = args.cap or (400 if tier == "expert" else 500)
        t0 = time.perf_counter()
        rows = []
        for i in range(args.seeds):
            seed = args.first_seed + i
            profile = EXPERT if tier == "expert" else sample_operator(tier, i % args.operators)
            expert = SquareExpert(env, profile, np.random.default_rng([seed, 7]))
            row = run_episode(env, expert, seed, cap)
            rows.append(row)
            if out is not None:
                record = {"tier": tier, "operator": profile.name, "seed": seed, **row}
                out.write(json.dumps(record) + "\n")
                out.flush()
            if args.verbose:
                print(f"  {tier} op={profile.name} seed={seed} " +
                      " ".join(f"{k}={v:g}" for k, v in row.items()), flush=True)
        wall = time.perf_counter() - t0
        mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
        ok = [r["length"] for r in rows if r["success"]]
        steps = sum(r["length"] for r in rows)
        ok_len = float(np.mean(ok)) if ok else float("nan")
        print(f"{tier:10s} n={len(rows)} success={mean['success']:.3f} "
              f"mean_len={mean['length']:.1f} mean_len_success={ok_len:.1f} "
              f"action_change={mean['action_change']:.3f} "
              f"gripper_changes={mean['gripper_changes']:.2f} attempts={mean['attempts']:.2f} "
              f"wall={wall:.1f}s ({steps / wall:.0f} steps/s)", flush=True)


    if out is not None:
        out.close()


if __name__ == "__main__":
    main()
