"""Record real scripted-operator attempts (successes and failures) in the simulator, through
RecordEpisodes -> RobomimicWriter. The quality tests and ``bench_quality.py`` draw their
failed attempts from here until ``dq collect --keep-failures`` writes them (filter key
``failed``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["record_attempts"]


def record_attempts(path: Path, plan: Sequence[tuple[str, int, int]]) -> Path:
    """Record one attempt per ``(tier, horizon, reset seed)`` into a new robomimic file.

    Attempts that end before the expert finishes are real failed attempts (demo attribute
    ``success`` False); operator ``k`` of the plan gets personality seed ``100 + k``.
    """
    import gymnasium as gym

    import dq_envs  # noqa: F401
    from dq_datasets.hdf5 import RobomimicWriter
    from dq_envs.operators import SquareExpert, sample_operator
    from dq_wrappers import RecordEpisodes

    envs: dict[int, RecordEpisodes] = {}
    writer = None
    try:
        for k, (tier, horizon, seed) in enumerate(plan):
            if horizon not in envs:
                envs[horizon] = RecordEpisodes(gym.make("DQ/Square-v0", max_episode_steps=horizon))
            env = envs[horizon]
            if writer is None:
                writer = RobomimicWriter(path, env.env_args)
            env.sink = writer
            meta = {"operator": f"{tier}_operator_{1 + k % 2}", "tier": tier}
            env.reset(seed=seed, options={"episode_metadata": meta})
            robot_env = getattr(env.unwrapped, "robosuite_env")  # noqa: B009 - the DQ env exposes it, gym.Env does not
            expert = SquareExpert(robot_env, sample_operator(tier, 100 + k), np.random.default_rng(seed))  # type: ignore[arg-type]
            done = False
            while not done:
                _, _, term, trunc, _ = env.step(expert.act())
                done = term or trunc or expert.done
            env.end_episode()
    finally:
        for env in envs.values():
            env.close()
        if writer is not None:
            writer.close()
    return path
