"""Integration: real simulator -> ActionNoise -> RecordEpisodes -> robomimic HDF5 -> replay."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import dq_envs  # noqa: F401
from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter
from dq_envs.replay import env_from_args, replay_episode
from dq_envs.robosuite_env import RobosuiteEnv
from dq_wrappers import ActionNoise, RecordEpisodes, SuccessOnly

STEPS = 30


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "noisy.hdf5"
    base = gym.make("DQ/Square-v0", max_episode_steps=STEPS)
    env = RecordEpisodes(ActionNoise(base, sigma=0.1), metadata={"policy_id": "random", "sigma": 0.1})
    with RobomimicWriter(path, env.env_args) as writer:
        env.sink = writer
        rng = np.random.default_rng(0)
        for seed in (0, 1):
            env.reset(seed=seed, options={"episode_metadata": {"operator": f"op{seed}"}})
            for _ in range(STEPS):
                env.step(rng.uniform(-0.5, 0.5, 7))
    env.close()
    return path


def test_file_holds_labels_executed_actions_and_metadata(recorded):
    with RobomimicReader(recorded) as r:
        assert r.demos() == ["demo_0", "demo_1"] and r.total == 2 * STEPS
        assert r.env_args is not None
        assert r.env_args["env_name"] == "NutAssemblySquare" and r.env_args["type"] == 1
        ep = r.episode("demo_1")
        assert ep.actions.shape == (STEPS, 7) and ep.actions.dtype == np.float64
        assert ep.executed_actions is not None and ep.states is not None and ep.next_obs is not None
        assert ep.model_file is not None
        assert ep.executed_actions.shape == (STEPS, 7)
        diff = ep.executed_actions - ep.actions
        assert np.all(diff[:, 6] == 0) and np.abs(diff[:, :6]).max() > 0.05
        assert ep.states.shape == (STEPS, 45) and ep.obs["object"].shape == (STEPS, 14)
        assert np.array_equal(ep.next_obs["object"][:-1], ep.obs["object"][1:])
        assert ep.dones[-1] == 1 and ep.model_file.startswith("<mujoco")
        meta = r.metadata("demo_1")
        assert meta["operator"] == "op1" and meta["policy_id"] == "random" and meta["sigma"] == 0.1
        assert meta["reset_seed"] == 1 and isinstance(meta["placement_seed"], int)
        spec = json.loads(meta["env_spec"])
        assert spec["id"] == "DQ/Square-v0"
        assert [w["name"] for w in spec["additional_wrappers"]] == ["ActionNoise"]


def test_state_replay_reproduces_obs_and_action_replay_follows(recorded):
    with RobomimicReader(recorded) as r:
        assert r.env_args is not None
        env = env_from_args(r.env_args, obs_keys=r.obs_keys("demo_0"))
        try:
            for demo in r.demos():
                ep = r.episode(demo)
                assert ep.states is not None
                exact = replay_episode(env, ep.states, ep.obs, actions=ep.executed_actions)
                assert exact.steps_checked == STEPS
                assert exact.max_obs_error == 0.0, exact.obs_error
                exact_err = exact.action_replay_state_error
                assert exact_err is not None and exact_err < 1e-4, exact_err
                # the labels are not what ran: replaying them drifts away
                drift = replay_episode(env, ep.states, {}, actions=ep.actions, every=STEPS)
                assert drift.action_replay_state_error is not None
                assert drift.action_replay_state_error > 10 * exact_err
            # last: loading the XML replaces the model (recompiled from text, last digits differ)
            assert ep.states is not None
            with_xml = replay_episode(env, ep.states, ep.obs, model_xml=ep.model_file, every=5)
            assert 0 < with_xml.max_obs_error < 1e-6
        finally:
            env.close()


def test_success_only_with_real_writer(tmp_path):
    """Lift with the cube placed high: 'successful' episodes are kept, the others dropped."""
    base = gym.make("DQ/Lift-v0", max_episode_steps=3)
    path = tmp_path / "kept.hdf5"
    rec = RecordEpisodes(base)
    with RobomimicWriter(path, rec.env_args) as writer:
        keep = SuccessOnly(writer)
        rec.sink = keep
        for seed, lift in ((0, True), (1, False), (2, True)):
            rec.reset(seed=seed)
            if lift:
                u = base.unwrapped
                assert isinstance(u, RobosuiteEnv)
                s = u.get_state()
                s[1 + u.sim.model.get_joint_qpos_addr(u.robosuite_env.cube.joints[0])[0] + 2] = 0.95
                u.reset_to(s)
            for _ in range(3):
                rec.step(np.zeros(7))
    rec.close()
    assert (keep.kept, keep.dropped) == (2, 1) and keep.success_rate == pytest.approx(2 / 3)
    with RobomimicReader(path) as r:
        assert r.demos() == ["demo_0", "demo_1"]
        assert [r.metadata(d)["reset_seed"] for d in r.demos()] == [0, 2]
