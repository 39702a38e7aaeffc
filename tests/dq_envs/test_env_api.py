"""The Gymnasium contract of every env of the suite, on the real simulator."""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.wrappers import FlattenObservation

import dq_envs
from dq_envs.config import DEFAULT_OBS_KEYS, POLICY_OBS_KEYS
from dq_envs.robosuite_env import RobosuiteEnv

OBJECT_DIMS = {"DQ/Square-v0": 14, "DQ/Lift-v0": 10, "DQ/Can-v0": 14}
STATE_DIMS = {"DQ/Square-v0": 45, "DQ/Lift-v0": 32, "DQ/Can-v0": 71}


@pytest.fixture(scope="module", params=dq_envs.ENV_IDS)
def env(request):
    e = gym.make(request.param)
    yield e
    e.close()


def test_gymnasium_checker(env):
    with warnings.catch_warnings():
        # Observation bounds are open (poses, velocities), as in gymnasium-robotics.
        warnings.filterwarnings("ignore", message=".*infinity.*")
        gym_check_env(env.unwrapped, skip_render_check=True)


def test_sb3_checker(env):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(env, warn=False)


def test_spaces_and_info(env):
    env_id = env.spec.id
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
    assert set(env.observation_space.spaces) == set(DEFAULT_OBS_KEYS)
    assert env.observation_space["object"].shape == (OBJECT_DIMS[env_id],)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert info["state"].shape == (STATE_DIMS[env_id],) and info["state"].dtype == np.float64
    assert info["is_success"] is False and info["task_stage"] == 0
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    assert set(info) >= {"is_success", "task_stage", "state"}
    assert 0 <= info["task_stage"] <= 4
    assert (terminated, truncated) == (False, False)


def test_flatten_observation(env):
    flat = FlattenObservation(env)
    obs, _ = flat.reset(seed=1)
    assert obs.shape == flat.observation_space.shape
    assert obs.shape[0] == sum(s.shape[0] for s in env.observation_space.spaces.values())


def test_env_metadata_rebuilds_with_robosuite(env):
    import robosuite

    meta = env.unwrapped.env_metadata()
    assert meta["type"] == 1 and meta["env_version"] == robosuite.__version__
    kwargs = json.loads(json.dumps(meta["env_kwargs"]))  # survives the JSON of @env_args
    assert kwargs["env_name"] == meta["env_name"] and kwargs["control_freq"] == 20
    assert kwargs["controller_configs"]["body_parts"]["right"]["type"] == "OSC_POSE"
    assert kwargs["controller_configs"]["body_parts"]["right"]["input_type"] == "delta"
    raw = robosuite.make(**kwargs)
    try:
        raw.reset()
        raw.sim.set_state_from_flattened(env.unwrapped.get_state())
        raw.sim.forward()
        assert raw.sim.get_state().flatten().shape == env.unwrapped.get_state().shape
    finally:
        raw.close()


def test_horizon_truncates():
    env = gym.make("DQ/Lift-v0", max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(7, np.float32))[3] for _ in range(3)]
    assert flags == [False, False, True]
    env.close()


def test_obs_keys_narrowing_and_bad_kwargs():
    env = gym.make("DQ/Square-v0", obs_keys=POLICY_OBS_KEYS)
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    assert isinstance(u, RobosuiteEnv)
    assert list(u.obs_keys) == list(POLICY_OBS_KEYS) and set(obs) == set(POLICY_OBS_KEYS)
    env.close()
    with pytest.raises(ValueError, match="nope"):
        gym.make("DQ/Square-v0", obs_keys=["nope"])
    with pytest.raises(ValueError, match="render_mode"):
        gym.make("DQ/Square-v0", render_mode="human")
    with pytest.raises(ValueError, match="unknown task"):
        RobosuiteEnv(task="Stack")


def test_bad_action_raises():
    env = gym.make("DQ/Lift-v0", disable_env_checker=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan] * 7))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(6))
    env.close()


def test_terminate_on_success_kwarg():
    """Lift the cube by setting the state: success is reported, and terminates only when asked."""
    for terminate in (False, True):
        env = gym.make("DQ/Lift-v0", terminate_on_success=terminate)
        env.reset(seed=0)
        u = env.unwrapped
        assert isinstance(u, RobosuiteEnv)
        state = u.get_state()
        qpos_addr = u.sim.model.get_joint_qpos_addr(u.robosuite_env.cube.joints[0])[0]
        state[1 + qpos_addr + 2] = 0.95  # [time, qpos..., qvel...]: cube z well above the table
        _, info = u.reset_to(state)
        assert info["is_success"] and info["task_stage"] == 4
        _, _, terminated, _, info = env.step(np.zeros(7, np.float32))
        assert info["is_success"] and terminated is terminate
        env.close()
