"""Task descriptors: the object layout, placement, workspace and control frequency come from the
file's env_args (never a fixed column slice or 20 Hz), and agree with dq_envs and the simulator."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from dq_datasets import open_dataset, samplers
from dq_datasets.hdf5 import RobomimicWriter
from dq_datasets.metrics.synthetic import synthetic_dataset
from dq_datasets.metrics.table import metrics_table
from dq_datasets.tasks import KNOWN_TASKS, UnknownTaskError, task_descriptor
from dq_envs.robosuite_env import RobosuiteEnv

NEW = {"env_name": "NutAssemblySquare", "env_version": "1.5.2", "type": 1, "env_kwargs": {}}
OLD = {"env_name": "NutAssemblySquare", "env_version": "1.4.1", "type": 1, "env_kwargs": {}}


def _write(path, env_args, episodes):
    with RobomimicWriter(path, env_args) as w:
        for ep in episodes:
            w.add_episode(ep)
    return path


def _legacy(ep):
    """The same episode with robosuite <= 1.4's object layout (object pos/quat first)."""
    o = ep.obs["object"]
    moved = np.concatenate([o[:, 7:14], o[:, 0:7]], axis=1)
    obs = dict(ep.obs, object=moved)
    nxt = None if ep.next_obs is None else dict(ep.next_obs, object=np.concatenate([ep.next_obs["object"][:, 7:14], ep.next_obs["object"][:, 0:7]], axis=1))
    return type(ep)(**{**ep.__dict__, "obs": obs, "next_obs": nxt})


def test_descriptors_agree_with_dq_envs_config():
    from dq_envs.config import TASKS

    for cfg in TASKS.values():
        for new in (True, False):
            desc = KNOWN_TASKS[(cfg.robosuite_env, new)]
            assert desc.control_freq == cfg.control_freq
    assert {k[0] for k in KNOWN_TASKS} == {c.robosuite_env for c in TASKS.values()}


@pytest.mark.parametrize("task", ["Square", "Lift", "Can"])
def test_object_pos_columns_are_the_object_position_in_the_simulator(task):
    import gymnasium as gym

    import dq_envs  # noqa: F401 - registers the suite

    env = gym.make(f"DQ/{task}-v0", obs_keys=["object"])
    try:
        obs, _ = env.reset(seed=3)
        u = env.unwrapped
        assert isinstance(u, RobosuiteEnv)
        desc = task_descriptor(u.env_metadata())
        rs = u.robosuite_env
        body = {"Square": "SquareNut", "Can": "Can"}.get(task)
        body_id = rs.obj_body_id[body] if body else rs.cube_body_id
        assert obs["object"].shape == (desc.object_dim,)
        np.testing.assert_allclose(obs["object"][desc.object_slice("object_pos")], rs.sim.data.body_xpos[body_id], atol=1e-9)
        (x0, x1), (y0, y1) = desc.placement()
        x, y = rs.sim.data.body_xpos[body_id][:2]
        # the object settles a little after placement; it starts in (or within a few mm of) the range
        assert x0 - 0.01 <= x <= x1 + 0.01 and y0 - 0.01 <= y <= y1 + 0.01
    finally:
        env.close()


def test_stratified_start_reads_the_files_layout(tmp_path):
    eps = [ep for _, ep in synthetic_dataset(4, seed=1, mean_length=50)]
    new = open_dataset(_write(tmp_path / "new.hdf5", NEW, eps))
    old = open_dataset(_write(tmp_path / "old.hdf5", OLD, [_legacy(e) for e in eps]))
    np.testing.assert_array_equal(samplers.start_positions(new), samplers.start_positions(old))
    assert samplers.stratified_start(new, 5, seed=2).names == samplers.stratified_start(old, 5, seed=2).names
    assert new.table(metrics=True)["nut_x0"].tolist() == old.table(metrics=True)["nut_x0"].tolist()


def test_unknown_task_is_a_clear_error(tmp_path):
    eps = [ep for _, ep in synthetic_dataset(1, seed=1, mean_length=50)]
    v = open_dataset(_write(tmp_path / "x.hdf5", {"env_name": "Stack", "env_version": "1.5.2"}, eps))
    with pytest.raises(UnknownTaskError, match="Stack"):
        samplers.stratified_start(v, 2)
    with pytest.raises(UnknownTaskError):
        v.table(metrics=True)
    t = v.table(metrics=True, control_freq=20)  # explicit rate: metrics, start position unknown
    assert bool(t["nut_x0"].isna().all()) and bool(t["length"].notna().all())
    with pytest.raises(UnknownTaskError, match="env_version"):
        task_descriptor({"env_name": "NutAssemblySquare"})


def test_control_frequency_comes_from_the_file(tmp_path):
    eps = [ep for _, ep in synthetic_dataset(1, seed=1, mean_length=50)]
    slow = dict(NEW, env_kwargs={"control_freq": 10})
    t20 = open_dataset(_write(tmp_path / "a.hdf5", NEW, eps)).table(metrics=True)
    t10 = open_dataset(_write(tmp_path / "b.hdf5", slow, eps)).table(metrics=True)
    np.testing.assert_allclose(t10["duration_s"].to_numpy(), 2 * t20["duration_s"].to_numpy())
    np.testing.assert_allclose(t10["rms_jerk"].to_numpy(), t20["rms_jerk"].to_numpy() / 8, rtol=1e-9)


def test_smooth_ranked_is_ranked_within_the_view(tmp_path):
    pairs = synthetic_dataset(4, seed=5, mean_length=50)
    v = open_dataset(_write(tmp_path / "a.hdf5", NEW, [ep for _, ep in pairs]))
    rng = np.random.default_rng(0)
    for _ in range(5):
        sub = v.sample(6, seed=int(rng.integers(1 << 30)))
        got = sub.table(metrics=True)["smooth_ranked"].to_numpy()
        alone = metrics_table(list(sub.episodes()))["smooth_ranked"].to_numpy()
        np.testing.assert_array_equal(got, alone)
        best = sub.bottom("smooth_ranked", 2).table(metrics=True)
        np.testing.assert_array_equal(np.sort(sub.table(metrics=True).loc[best.index, "smooth_ranked"]), np.sort(alone)[:2])


def _content(view):
    return [hashlib.sha256(a["actions"].tobytes()).hexdigest() for _, a in view.arrays(["actions"])]


def test_rank_ties_do_not_depend_on_file_order(tmp_path):
    eps = [ep for _, ep in synthetic_dataset(6, seed=2, mean_length=50)]
    a = open_dataset(_write(tmp_path / "a.hdf5", NEW, eps))
    b = open_dataset(a.take(list(reversed(a.names))).to_hdf5(tmp_path / "b.hdf5"))
    t = a.table(metrics=True)["gripper_transitions"]
    assert t.duplicated().any(), "the fixture needs ties"
    for n in range(1, len(a)):
        assert sorted(_content(a.bottom("gripper_transitions", n))) == sorted(_content(b.bottom("gripper_transitions", n)))
        assert sorted(_content(a.top("gripper_transitions", n))) == sorted(_content(b.top("gripper_transitions", n)))
    # a different tie seed may choose differently among the tied, never outside the tie
    k = 3
    ranked = a.bottom("gripper_transitions", k, tie_seed=7).table(metrics=True)["gripper_transitions"]
    assert ranked.max() <= sorted(t)[k - 1]
