"""The 0-4 rubric along a real scripted demonstration: it climbs through every stage."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import dq_envs  # noqa: F401
from dq_envs.operators import EXPERT, SquareExpert
from dq_envs.robosuite_env import RobosuiteEnv


def test_square_stages_climb_during_an_expert_demo():
    env = gym.make("DQ/Square-v0")
    _, info = env.reset(seed=2)
    u = env.unwrapped
    assert isinstance(u, RobosuiteEnv)
    expert = SquareExpert(u.robosuite_env, EXPERT, np.random.default_rng(0))
    stages = [info["task_stage"]]
    while not expert.done and len(stages) < 400:
        stages.append(env.step(expert.act())[4]["task_stage"])
    env.close()
    first = {s: stages.index(s) for s in range(5) if s in stages}
    assert sorted(first) == [0, 1, 2, 3, 4], stages
    assert first[0] < first[1] < first[2] < first[3] < first[4]
    assert stages[-1] == 4
