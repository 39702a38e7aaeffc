"""A fake env for wrapper unit tests (in the spirit of Gymnasium's GenericTestEnv): it echoes the
action it was stepped with in the observation, so a test can see what the env executed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from dq_embodiment.robots import ROBOSUITE_PANDA


class EchoEnv(gym.Env):
    """Observation ``{"executed": last action the env saw, "t": [step]}``; success from step ``k``.
    Its actions are laid out as robosuite's Panda's (``embodiment``: 6 deltas, then the gripper)."""

    embodiment = ROBOSUITE_PANDA

    def __init__(self, success_at: int | None = 3, horizon: int = 100):
        self.action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
        self.observation_space = gym.spaces.Dict(
            {"executed": gym.spaces.Box(-1, 1, (7,), np.float64), "t": gym.spaces.Box(0, np.inf, (1,), np.float64)}
        )
        self.success_at, self.horizon, self.t = success_at, horizon, 0

    def _obs(self, a):
        return {"executed": np.asarray(a, np.float64), "t": np.array([float(self.t)])}

    def _info(self):
        ok = self.success_at is not None and self.t >= self.success_at
        return {"is_success": ok, "task_stage": 4 if ok else 1, "state": np.array([float(self.t), 0.5])}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.env_rng_draw = float(self.np_random.random())  # the env's own stream, for checks
        info = self._info()
        info["placement_seed"] = 1234
        return self._obs(np.zeros(7)), info

    def step(self, action):
        self.t += 1
        info = self._info()
        return self._obs(action), float(info["is_success"]), False, self.t >= self.horizon, info

    def env_metadata(self):
        return {"env_name": "Echo", "env_version": "0", "type": 2, "env_kwargs": {}}

    def get_model_xml(self):
        return "<mujoco/>"


@pytest.fixture
def echo_env():
    return EchoEnv
