"""Determinism and state replay on the real simulator."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import dq_envs  # noqa: F401
from dq_envs.robosuite_env import RobosuiteEnv

ROLLOUT = """
import hashlib, sys, numpy as np, gymnasium as gym, dq_envs
env = gym.make("DQ/Square-v0")
h = hashlib.sha256()
for seed in (7, 8):
    obs, info = env.reset(seed=seed)
    h.update(info["state"].tobytes())
    actions = np.random.default_rng(seed).uniform(-1, 1, (40, 7))
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        h.update(info["state"].tobytes()); h.update(obs["object"].tobytes())
print(h.hexdigest())
"""


def test_same_trajectory_in_two_processes(python_exe, subprocess_env):
    digests = []
    for _ in range(2):
        out = subprocess.run(
            [python_exe, "-c", ROLLOUT], capture_output=True, text=True, env=subprocess_env, check=True
        )
        digests.append(out.stdout.strip().splitlines()[-1])
    assert digests[0] == digests[1] and len(digests[0]) == 64


@pytest.fixture(scope="module")
def square():
    env = gym.make("DQ/Square-v0")
    yield env
    env.close()


def test_reset_seed_gives_same_placement_and_trajectory(square):
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 7))

    def run(seed):
        obs, info = square.reset(seed=seed)
        states = [info["state"]]
        for a in actions:
            states.append(square.step(a)[4]["state"])
        return obs, np.array(states)

    o1, s1 = run(11)
    square.reset(seed=99)  # something in between must not matter
    square.step(actions[0])
    o2, s2 = run(11)
    o3, _ = run(12)
    assert np.array_equal(s1, s2)
    assert np.array_equal(o1["object"], o2["object"])
    assert not np.array_equal(o1["object"], o3["object"])


def test_unseeded_resets_continue_the_stream(square):
    square.reset(seed=5)
    a = square.reset()[0]["object"]
    square.reset(seed=5)
    b = square.reset()[0]["object"]
    assert np.array_equal(a, b)


def test_reset_to_reproduces_observations_exactly(square):
    obs, info = square.reset(seed=3)
    recorded = [(info["state"], obs)]
    for a in np.random.default_rng(1).uniform(-1, 1, (60, 7)):
        obs, _, _, _, info = square.step(a)
        recorded.append((info["state"], obs))
    for state, expected in recorded[::7]:
        got, got_info = square.unwrapped.reset_to(state)
        assert np.array_equal(got_info["state"], state)
        for k in expected:
            assert np.array_equal(got[k], expected[k]), k


def test_reset_to_with_model_xml():
    env = gym.make("DQ/Square-v0")  # its own env: loading XML replaces the model
    u = env.unwrapped
    assert isinstance(u, RobosuiteEnv)
    obs, info = env.reset(seed=4)
    xml = u.get_model_xml()
    env.reset(seed=40)
    got, got_info = u.reset_to(info["state"], model_xml=xml)
    assert np.array_equal(got_info["state"], info["state"])
    for k in obs:  # the model recompiled from XML text differs in the last printed digits
        np.testing.assert_allclose(got[k], obs[k], rtol=0, atol=1e-6, err_msg=k)
    with pytest.raises(ValueError, match="state shape"):
        u.reset_to(np.zeros(3))
    env.close()


def test_dynamics_match_raw_robosuite(square):
    """Same actions on robosuite.make(**env_kwargs) give the same states: the wrapper adds nothing."""
    import robosuite

    obs, info = square.reset(seed=21)
    raw = robosuite.make(**square.unwrapped.env_metadata()["env_kwargs"])
    try:
        raw.rng.bit_generator.state = np.random.default_rng(info["placement_seed"]).bit_generator.state
        raw.reset()
        assert np.array_equal(raw.sim.get_state().flatten(), info["state"])
        for a in np.random.default_rng(2).uniform(-1, 1, (25, 7)):
            dq_state = square.step(a)[4]["state"]
            raw.step(a)
            assert np.array_equal(raw.sim.get_state().flatten(), dq_state)
    finally:
        raw.close()


def test_replaying_actions_from_first_state_follows_the_trajectory(square):
    obs, info = square.reset(seed=8)
    actions = np.random.default_rng(5).uniform(-1, 1, (80, 7))
    states = [info["state"]]
    for a in actions:
        states.append(square.step(a)[4]["state"])
    square.reset(seed=80)  # another episode in between: controller state must not leak
    square.step(actions[0])
    square.unwrapped.reset_to(states[0])
    replayed = [states[0]] + [square.step(a)[4]["state"] for a in actions]
    err = np.abs(np.array(replayed) - np.array(states)).max()
    assert err < 1e-3, err


def test_async_vector_env_steps():
    envs = gym.make_vec("DQ/Lift-v0", num_envs=2, vectorization_mode="async")
    try:
        # VectorEnv.reset is annotated seed: int | None; the sync/async vector envs take one seed per env
        obs, info = envs.reset(seed=[0, 1])  # pyright: ignore[reportArgumentType]
        assert obs["object"].shape == (2, 10)
        assert not np.array_equal(obs["object"][0], obs["object"][1])
        for _ in range(3):
            obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
        assert obs["robot0_eef_pos"].shape == (2, 3) and rew.shape == (2,)
        assert info["task_stage"].shape == (2,)
    finally:
        envs.close()


def _lift_first_obs() -> tuple[list[float], bytes]:
    env = gym.make("DQ/Lift-v0")
    try:
        rs = env.unwrapped.robosuite_env  # pyright: ignore[reportAttributeAccessIssue]
        size = rs.sim.model.geom_size[rs.sim.model.geom_name2id("cube_g0")].tolist()
        obs, _ = env.reset(seed=3)
        return size, b"".join(np.ascontiguousarray(obs[k]).tobytes() for k in sorted(obs))
    finally:
        env.close()


def test_lift_is_the_same_env_in_every_construction_and_process():
    """robosuite draws the cube's size while it builds Lift: the construction is seeded."""
    here = _lift_first_obs()
    assert _lift_first_obs() == here
    code = ("import hashlib, json, sys\nsys.path.insert(0, '.')\nfrom tests.dq_envs.test_determinism import "
            "_lift_first_obs\nsize, obs = _lift_first_obs()\nprint(json.dumps([size, hashlib.sha256(obs).hexdigest()]))")
    out = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[2], capture_output=True,
                         text=True, check=True).stdout.splitlines()[-1]
    assert json.loads(out) == [here[0], hashlib.sha256(here[1]).hexdigest()]
