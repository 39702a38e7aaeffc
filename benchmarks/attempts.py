"""Record real scripted-operator attempts (successes and failures) in the simulator, through
RecordEpisodes -> RobomimicWriter. The quality tests and ``bench_quality.py`` draw their
failed attempts from here until ``dq collect --keep-failures`` writes them (filter key
``failed``)."""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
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

    env = RecordEpisodes(gym.make("DQ/Square-v0", max_episode_steps=max(h for _, h, _ in plan)))
    try:
        with RobomimicWriter(path, env.env_args) as writer:
            env.sink = writer
            for k, (tier, horizon, seed) in enumerate(plan):
                meta = {"operator": f"{tier}_operator_{1 + k % 2}", "tier": tier}
                env.reset(seed=seed, options={"episode_metadata": meta})
                robot_env = getattr(env.unwrapped, "robosuite_env")  # noqa: B009 - the DQ env has it, gym.Env does not
                expert = SquareExpert(robot_env, sample_operator(tier, 100 + k), np.random.default_rng(seed))  # type: ignore[arg-type]
                steps, done = 0, False
                while not done:  # one env for every horizon: the attempt is cut after `horizon` steps
                    _, _, term, trunc, _ = env.step(expert.act())
                    steps += 1
                    done = term or trunc or expert.done or steps >= horizon
                env.end_episode()
    finally:
        env.close()
    return path
