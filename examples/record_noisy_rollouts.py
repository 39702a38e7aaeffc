"""Record noisy rollouts of a policy, clean actions as labels, keeping only successes
(the curation study, section 3.3), into a robomimic HDF5 file.

    .venv/bin/python examples/record_noisy_rollouts.py --out datasets/noisy.hdf5 --episodes 3

Any policy callable ``policy(obs) -> action`` works; this example uses the suite's scripted
Square expert when it is available, else random actions (which rarely succeed: use
``--keep-all`` to see episodes in the file then).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import dq_envs  # noqa: F401
from dq_datasets.hdf5 import RobomimicWriter
from dq_wrappers import ActionNoise, RecordEpisodes, SuccessOnly


class RandomPolicy:
    def __init__(self, seed: int) -> None:
        self.rng, self.done = np.random.default_rng(seed), False

    def reset(self) -> None:
        pass

    def act(self) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 7)


def make_policy(env: gym.Env, kind: str, seed: int):
    """Anything with ``reset()``, ``act()`` and ``done`` works here (a trained policy, too)."""
    if kind == "random":
        return RandomPolicy(seed)
    from dq_envs.operators import SquareExpert, sample_operator
    from dq_envs.robosuite_env import RobosuiteEnv

    raw = env.unwrapped
    if not isinstance(raw, RobosuiteEnv):
        raise TypeError(f"the scripted expert drives a DQ env, got {raw!r}")
    return SquareExpert(raw.robosuite_env, sample_operator("proficient", seed), np.random.default_rng(seed))


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    p.add_argument("--out", type=Path, default=Path("datasets/noisy_rollouts.hdf5"))
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--sigma", type=float, default=0.05)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--policy", choices=["expert", "random"], default="expert")
    p.add_argument("--keep-all", action="store_true", help="keep failed episodes too")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    base = gym.make("DQ/Square-v0", max_episode_steps=args.steps)
    env = RecordEpisodes(ActionNoise(base, sigma=args.sigma), metadata={"policy_id": args.policy, "sigma": args.sigma})
    policy = make_policy(base, args.policy, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with RobomimicWriter(args.out, env.env_args, mode="a" if args.out.exists() else "x") as writer:
        sink = writer if args.keep_all else SuccessOnly(writer)
        env.sink = sink
        for ep in range(args.episodes):
            env.reset(seed=args.seed + ep)
            policy.reset()
            done = False
            while not done:  # the expert is done a few steps after releasing the nut
                _, _, terminated, truncated, _ = env.step(policy.act())
                done = terminated or truncated or policy.done
        env.close()  # hands the last episode to the sink: before the writer closes
    if isinstance(sink, SuccessOnly):
        print(f"kept {sink.kept}, dropped {sink.dropped}, rollout success rate {sink.success_rate:.2f}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
