"""``dq demo``: the main job on the embedded default - make the env, roll out, report."""

from __future__ import annotations

import numpy as np
import typer
from rich.console import Console
from rich.table import Table


def demo(
    env_id: str = typer.Option("DQ/Square-v0", help="environment id"),
    episodes: int = typer.Option(2, min=1, help="episodes to roll out"),
    steps: int = typer.Option(60, min=1, help="steps per episode"),
    seed: int = typer.Option(0, help="reset seed of the first episode"),
) -> None:
    """Make the environment, run a random-action rollout and print what happened."""
    import gymnasium as gym

    import dq_envs  # noqa: F401

    console = Console()
    env = gym.make(env_id, max_episode_steps=steps)
    console.print(f"[bold]{env_id}[/]: {env.unwrapped.task.robosuite_env}, action {env.action_space}")
    console.print("observation keys: " + ", ".join(f"{k}{v.shape}" for k, v in env.observation_space.items()))
    table = Table("episode", "seed", "steps", "return", "max stage", "success", "nut/object moved (m)")
    rng = np.random.default_rng(seed)
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        start = obs["object"].copy()
        total, max_stage, success, n = 0.0, info["task_stage"], False, 0
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 7))
            total += reward
            n += 1
            max_stage = max(max_stage, info["task_stage"])
            success |= info["is_success"]
            done = terminated or truncated
        moved = float(np.linalg.norm(obs["object"][-7:-4] - start[-7:-4]))
        table.add_row(str(ep), str(seed + ep), str(n), f"{total:.1f}", str(max_stage), str(success), f"{moved:.3f}")
    env.close()
    console.print(table)
