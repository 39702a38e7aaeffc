"""ActionNoise on the fake env (math and seeding) and on the real one (spec travels)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from dq_wrappers import ActionNoise

from .conftest import EchoEnv


def test_noise_only_on_chosen_dims_and_clipped(echo_env):
    env = ActionNoise(echo_env(), sigma=0.5)
    env.reset(seed=0)
    clean = np.array([0.9, -0.9, 0.0, 0.2, -0.2, 0.0, 1.0])
    seen, noises = [], []
    for _ in range(200):
        obs, _, _, _, info = env.step(clean)
        seen.append(obs["executed"])
        noises.append(info["action_noise"])
        assert np.array_equal(info["executed_action"], obs["executed"])
    seen, noises = np.array(seen), np.array(noises)
    assert np.all(seen[:, 6] == 1.0) and np.all(noises[:, 6] == 0.0)  # gripper untouched
    assert seen.min() >= -1.0 and seen.max() <= 1.0
    assert np.array_equal(seen, np.clip(clean + noises, -1, 1))
    assert abs(noises[:, :6].std() - 0.5) < 0.05


def test_per_dim_sigma():
    env = ActionNoise(gym.make("Pendulum-v1"), sigma=[0.0], dims=[0])
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.5], np.float32))
    assert info["action_noise"][0] == 0.0


def test_seeded_from_reset_and_independent_of_env_stream(echo_env):
    def draw(seed):
        env = ActionNoise(echo_env(), sigma=0.1)
        env.reset(seed=seed)
        u = env.unwrapped
        assert isinstance(u, EchoEnv)
        env_draw = u.env_rng_draw
        noise = np.array([env.step(np.zeros(7))[4]["action_noise"] for _ in range(5)])
        return noise, env_draw, u.np_random.random()  # the env's stream after the steps

    a, env_a, after_a = draw(1)
    b, _, _ = draw(1)
    c, _, _ = draw(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    bare = echo_env()
    bare.reset(seed=1)
    assert bare.env_rng_draw == env_a
    # Stepping with noise must leave the env's own generator where it was: drawing the noise from
    # env.np_random would shift the simulator's random stream (and fail here).
    assert bare.np_random.random() == after_a


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sigma": -0.1}, "finite and >= 0"),
        ({"sigma": float("nan")}, "finite and >= 0"),
        ({"sigma": [0.1, 0.2]}, "one value per dim"),
        ({"sigma": 0.1, "dims": [7]}, "dims must be"),
        ({"sigma": 0.1, "dims": [0, 0]}, "dims must be"),
    ],
)
def test_bad_settings_raise_at_construction(echo_env, kwargs, match):
    with pytest.raises(ValueError, match=match):
        ActionNoise(echo_env(), **kwargs)


def test_settings_travel_into_env_spec():
    import dq_envs  # noqa: F401

    env = ActionNoise(gym.make("DQ/Lift-v0"), sigma=0.08)
    spec = env.spec
    assert spec is not None
    assert spec.additional_wrappers[-1].name == "ActionNoise"
    assert spec.additional_wrappers[-1].kwargs == {"sigma": 0.08, "dims": None}
    assert "ActionNoise" in spec.to_json()
    env.close()


def test_default_dims_follow_the_embodiment(echo_env):
    from dq_embodiment.lerobot import embodiment_from_info
    from dq_wrappers import noise_dims

    assert ActionNoise(echo_env(), sigma=0.1).dims == (0, 1, 2, 3, 4, 5)  # robosuite's Panda: not the gripper (6)

    class NoLayout(EchoEnv):
        embodiment = None

    assert ActionNoise(NoLayout(), sigma=0.1).dims == tuple(range(7))  # nothing says which column is a gripper
    so101 = embodiment_from_info({"robot_type": "so101_follower", "features": {"action": {"shape": [7], "names": None}}})
    # a 7-wide action whose layout the SO-101 does not have: every column
    assert noise_dims(type("E", (EchoEnv,), {"embodiment": so101})(), 7) == tuple(range(7))
    gripper_first = embodiment_from_info({"robot_type": "koch_follower", "features": {"action": {"shape": [6], "names": [
        "gripper.pos", "shoulder_pan.pos", "shoulder_lift.pos", "elbow_flex.pos", "wrist_flex.pos", "wrist_roll.pos"]}}})
    assert noise_dims(type("E", (EchoEnv,), {"embodiment": gripper_first})(), 6) == (1, 2, 3, 4, 5)
