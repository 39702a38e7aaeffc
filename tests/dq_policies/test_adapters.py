"""Policy adapters: SB3 models through predict, callables, scripted operators; the registry."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import dq_envs  # noqa: F401
from dq_errors import DQError
from dq_policies import (
    CallablePolicy,
    PolicyError,
    RandomPolicy,
    load_policy,
    registered_policies,
)
from dq_policies.protocol import Policy


@pytest.fixture(scope="module")
def lift():
    env = gym.make("DQ/Lift-v0", max_episode_steps=50)
    yield env
    env.close()


@pytest.mark.parametrize("flat", [True, False], ids=["FlattenObservation", "MultiInputPolicy"])
def test_sb3_adapter_predicts_like_the_model(lift, tmp_path, flat):
    from stable_baselines3 import PPO

    train_env = gym.wrappers.FlattenObservation(lift) if flat else lift
    model = PPO("MlpPolicy" if flat else "MultiInputPolicy", train_env, n_steps=64, batch_size=32, n_epochs=1, seed=0)
    model.learn(total_timesteps=128)
    path = tmp_path / "ppo_lift.zip"
    model.save(path)
    policy = load_policy(f"sb3:{path}")
    assert isinstance(policy, Policy) and policy.policy_id == f"sb3:{path}"
    obs, _ = lift.reset(seed=1)
    policy.reset(seed=0, env=lift.unwrapped)
    for _ in range(5):
        model_obs: Any = gym.spaces.flatten(lift.observation_space, obs) if flat else obs
        expected, _ = model.predict(model_obs, deterministic=True)
        got = policy.act(obs)
        assert got.shape == (7,) and np.array_equal(got, np.asarray(expected, dtype=np.float64))
        obs, *_ = lift.step(got)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    assert policy.act_batch(batch).shape == (2, 7)


def test_callable_and_random_are_seeded():
    p = CallablePolicy(lambda obs, rng: rng.uniform(-1, 1, 7), policy_id="noise")
    p.reset(seed=5)
    a = p.act({})
    p.reset(seed=5)
    assert np.array_equal(a, p.act({}))
    r = RandomPolicy()
    r.reset(seed=2, n=3)
    assert r.act_batch({}).shape == (3, 7)
    with pytest.raises(PolicyError, match="callable"):
        CallablePolicy(42)  # type: ignore[arg-type]


def test_registry_refuses_unknown_specs(tmp_path):
    with pytest.raises(PolicyError, match="not a registry name") as e:
        load_policy("bc_rnn_best")
    assert "random" in str(e.value) and "scripted:expert" in str(e.value) and "sb3:PATH.zip" in str(e.value)
    with pytest.raises(PolicyError, match="no such file"):
        load_policy(f"sb3:{tmp_path / 'missing.zip'}")
    with pytest.raises(PolicyError, match="no worse_operator_9"):
        load_policy("scripted:worse_operator_9")
    with pytest.raises(PolicyError, match="unknown policy"):
        load_policy("scripted:genius-1")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(DQError):  # no checkpoint module yet, or the checkpoint loader refuses it
        load_policy(str(junk))
    assert "random" in registered_policies()


def test_scripted_operator_needs_the_env_and_a_square_task(lift):
    p = load_policy("scripted:okay-3")
    with pytest.raises(PolicyError, match="unwrapped DQ env"):
        p.reset(seed=0)
    with pytest.raises(PolicyError, match="no scripted operator for task 'Lift'"):
        p.reset(seed=0, env=lift.unwrapped)
    with pytest.raises(PolicyError, match="reset"):
        p.act({})


def test_random_policy_takes_the_width_of_the_envs_action_space():
    from gymnasium.spaces import Box

    class Wide:
        action_space = Box(-1.0, 1.0, (9,))

    r = RandomPolicy()
    r.reset(seed=0, env=Wide())
    assert r.act({}).shape == (9,)
    fixed = RandomPolicy(action_dim=3)
    fixed.reset(seed=0, env=Wide())  # a width given explicitly stays
    assert fixed.act({}).shape == (3,)
