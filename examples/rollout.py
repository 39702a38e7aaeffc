"""Roll out a policy callable in DQ/Square-v0 and print per-step task stages.

    .venv/bin/python examples/rollout.py
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import dq_envs  # noqa: F401  (registers DQ/*)


def random_policy(obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, 7)


def main() -> None:
    env = gym.make("DQ/Square-v0", max_episode_steps=50)
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=0)
    stages = [info["task_stage"]]
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(random_policy(obs, rng))
        stages.append(info["task_stage"])
        done = terminated or truncated
    print(f"{len(stages) - 1} steps, stages seen: {sorted(set(stages))}, success: {info['is_success']}")
    env.close()


if __name__ == "__main__":
    main()
