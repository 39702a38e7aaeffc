"""RobomimicWriter: layout and dtypes (robomimic's), round trip, numbering, masks, validation."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter, add_mask
from dq_datasets.schema import DatasetError, DatasetLockedError, EpisodeRecord, EpisodeSink, InvalidEpisodeError
from tests.h5nodes import h5_dataset, h5_group

ENV_ARGS = {"env_name": "NutAssemblySquare", "env_version": "1.5.2", "type": 1, "env_kwargs": {"control_freq": 20}}
# pyright reads np.int64 as the generic alias signedinteger[_64Bit], which isinstance refuses; this is the same class.
INT64 = np.dtype(np.int64).type


def make_episode(T: int = 12, seed: int = 0, **overrides: object) -> EpisodeRecord:
    rng = np.random.default_rng(seed)
    obs = {
        "robot0_eef_pos": rng.normal(size=(T + 1, 3)),
        "robot0_eef_quat_site": rng.normal(size=(T + 1, 4)).astype(np.float32),
        "agentview_image": rng.integers(0, 256, size=(T + 1, 8, 8, 3), dtype=np.uint8),
    }
    fields: dict[str, object] = dict(
        obs={k: v[:T] for k, v in obs.items()},
        next_obs={k: v[1:] for k, v in obs.items()},
        actions=rng.uniform(-1, 1, size=(T, 7)),
        rewards=rng.normal(size=T),
        dones=np.r_[np.zeros(T - 1, dtype=bool), True],
        states=rng.normal(size=(T, 45)),
        executed_actions=rng.uniform(-1, 1, size=(T, 7)),
        successes=np.r_[np.zeros(T - 2, dtype=bool), True, True],
        task_stages=np.minimum(np.arange(T) // 3, 4),
        model_file="<mujoco model='square'>" + "x" * 200_000 + "</mujoco>",
        seed=1234 + seed,
        metadata={
            "operator": "better_operator_1",
            "tier": "better",
            "sigma": 0.05,
            "n_retries": 2,
            "success": True,
            "wrapper_spec": {"name": "ActionNoise", "kwargs": {"sigma": 0.05}},
            "stage_times": [3, 7, 11],
            "note": None,
            "np_scalar": np.float32(0.5),
        },
    )
    fields.update(overrides)
    return EpisodeRecord(**fields)  # type: ignore[arg-type]


def test_layout_and_dtypes_match_formats(tmp_path: Path) -> None:
    path = tmp_path / "a.hdf5"
    with RobomimicWriter(path, ENV_ARGS) as w:
        assert isinstance(w, EpisodeSink)
        assert w.add_episode(make_episode(10)) == "demo_0"
        assert w.add_episode(make_episode(7, seed=1)) == "demo_1"
    with h5py.File(path, "r") as f:
        data = h5_group(f, "data")
        assert isinstance(data.attrs["total"], INT64) and data.attrs["total"] == 17
        assert data.attrs["env_args"] == json.dumps(ENV_ARGS, indent=4)
        assert h5py.check_string_dtype(data.attrs.get_id("env_args").dtype) is not None
        d = h5_group(data, "demo_0")
        assert isinstance(d.attrs["num_samples"], INT64) and d.attrs["num_samples"] == 10
        model_file = d.attrs["model_file"]
        assert isinstance(model_file, str) and len(model_file) > 200_000
        assert isinstance(d.attrs["seed"], INT64)
        expected = {
            "actions": np.float64, "states": np.float64, "rewards": np.float64, "dones": np.int64,
            "executed_actions": np.float64, "task_stages": np.int64, "successes": np.bool_,
            "obs/robot0_eef_pos": np.float64, "obs/robot0_eef_quat_site": np.float64,
            "obs/agentview_image": np.uint8, "next_obs/agentview_image": np.uint8,
        }  # fmt: skip
        for name, dtype in expected.items():
            assert h5_dataset(d, name).dtype == dtype, name
        assert h5_dataset(d, "actions").shape == (10, 7) and h5_dataset(d, "obs/agentview_image").shape == (10, 8, 8, 3)
        assert "mask" not in f


def test_round_trip_is_exact(tmp_path: Path) -> None:
    path = tmp_path / "a.hdf5"
    eps = [make_episode(9), make_episode(5, seed=3, next_obs=None, states=None, executed_actions=None)]
    with RobomimicWriter(path, ENV_ARGS) as w:
        names = [w.add_episode(e) for e in eps]
    with RobomimicReader(path) as r:
        assert r.demos() == names and r.env_args == ENV_ARGS and r.total == 14
        for name, ep in zip(names, eps):
            got = r.episode(name)
            for field in ("actions", "rewards", "states", "executed_actions", "successes", "task_stages"):
                want = getattr(ep, field)
                if want is None:
                    assert getattr(got, field) is None
                else:
                    assert np.array_equal(getattr(got, field), want), field
            assert got.dones.dtype == np.int64 and np.array_equal(got.dones, ep.dones.astype(np.int64))
            for group in ("obs", "next_obs"):
                want_g, got_g = getattr(ep, group), getattr(got, group)
                if want_g is None:
                    assert got_g is None
                    continue
                assert set(got_g) == set(want_g)
                for k, v in want_g.items():  # float32 widened to float64 is lossless: bit-equal back
                    assert got_g[k].astype(v.dtype).tobytes() == v.tobytes(), (group, k)
            meta = dict(ep.metadata, np_scalar=0.5)
            assert got.metadata == meta
            assert type(got.metadata["n_retries"]) is int and type(got.metadata["success"]) is bool
            assert got.model_file == ep.model_file and got.seed == ep.seed
            assert got.num_samples == ep.num_samples == r.num_samples(name)
        assert r.validate() == []
        part = r.episode(names[0], keys=["robot0_eef_pos"])
        assert list(part.obs) == ["robot0_eef_pos"] and list(part.next_obs or {}) == ["robot0_eef_pos"]


def test_numbering_and_append_continue(tmp_path: Path) -> None:
    path = tmp_path / "a.hdf5"
    with RobomimicWriter(path, ENV_ARGS) as w:
        assert [w.add_episode(make_episode(4, seed=i)) for i in range(3)] == ["demo_0", "demo_1", "demo_2"]
    with pytest.raises(FileExistsError):
        RobomimicWriter(path, ENV_ARGS)
    with RobomimicWriter(path, None, mode="a") as w:
        assert w.add_episode(make_episode(4)) == "demo_3"
        assert w.total == 16
    with RobomimicWriter(path, ENV_ARGS, mode="a") as w:  # same env_args: fine
        assert w.add_episode(make_episode(5)) == "demo_4"
    with pytest.raises(DatasetError, match="env_args differ"):
        RobomimicWriter(path, {"env_name": "Lift"}, mode="a")
    with RobomimicReader(path) as r:
        assert r.demos() == [f"demo_{i}" for i in range(5)] and r.total == 21
    with pytest.raises(ValueError, match="env_args is required"):
        RobomimicWriter(tmp_path / "b.hdf5", None)


def test_append_to_foreign_file_keeps_its_demos(tmp_path: Path) -> None:
    path = tmp_path / "rs.hdf5"
    with h5py.File(path, "w") as f:
        for i in (1, 2, 10):
            f.create_dataset(f"data/demo_{i}/actions", data=np.zeros((3, 7)))
    with RobomimicWriter(path, ENV_ARGS, mode="a") as w:
        assert w.repaired == [] and w.add_episode(make_episode(4)) == "demo_11"
    with RobomimicReader(path) as r:
        assert r.demos() == ["demo_1", "demo_2", "demo_10", "demo_11"] and r.total == 13


def test_lifecycle(tmp_path: Path) -> None:
    w = RobomimicWriter(tmp_path / "a.hdf5", ENV_ARGS)
    w.add_episode(make_episode(3))
    w.close()
    w.close()  # safe twice
    w.finalize()
    assert w.closed
    with pytest.raises(DatasetError, match="closed"):
        w.add_episode(make_episode(3))
    with pytest.raises(ValueError, match="mode"):
        RobomimicWriter(tmp_path / "c.hdf5", ENV_ARGS, mode="w")  # type: ignore[arg-type]


def test_second_writer_in_process_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "a.hdf5"
    with RobomimicWriter(path, ENV_ARGS):
        with pytest.raises(DatasetLockedError, match="a.hdf5"):
            RobomimicWriter(path, None, mode="a")
    with RobomimicWriter(path, None, mode="a"):  # released on close
        pass


def test_masks(tmp_path: Path) -> None:
    path = tmp_path / "a.hdf5"
    with RobomimicWriter(path, ENV_ARGS) as w:
        for i in range(4):
            w.add_episode(make_episode(3, seed=i))
        w.write_mask("train", ["demo_0", "demo_1", "demo_2"])
        w.write_mask("valid", ["demo_3"])
        with pytest.raises(FileExistsError, match="overwrite=True"):
            w.write_mask("train", ["demo_0"])
        w.write_mask("train", ["demo_0", "demo_2"], overwrite=True)
        with pytest.raises(ValueError, match="demo_9"):
            w.write_mask("bad", ["demo_0", "demo_9"])
        with pytest.raises(ValueError, match="more than once"):
            w.write_mask("bad", ["demo_0", "demo_0"])
        with pytest.raises(ValueError, match="without '/'"):
            w.write_mask("a/b", ["demo_0"])
    add_mask(path, "20_percent", ["demo_1"])
    with h5py.File(path, "r") as f:
        assert h5_dataset(f, "mask/train").dtype.kind == "S"
        assert h5_dataset(f, "mask/train")[()].tolist() == [b"demo_0", b"demo_2"]
        assert "bad" not in h5_group(f, "mask")
    with RobomimicReader(path) as r:
        assert r.filter_keys() == ["20_percent", "train", "valid"]
        assert r.mask("train") == ["demo_0", "demo_2"] and r.mask("valid") == ["demo_3"]
        with pytest.raises(KeyError, match="nope"):
            r.mask("nope")


def test_invalid_episode_writes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "a.hdf5"
    with RobomimicWriter(path, ENV_ARGS) as w:
        w.add_episode(make_episode(5))
        bad = make_episode(5, seed=1)
        bad.actions[2, 3] = np.nan
        with pytest.raises(InvalidEpisodeError, match="actions: contains NaN") as info:
            w.add_episode(bad)
        assert len(info.value.problems) == 1 and info.value.episode == "demo_1"
        assert w.demos() == ["demo_0"] and w.total == 5
        assert w.add_episode(make_episode(6, seed=2)) == "demo_1"
    with RobomimicReader(path) as r:
        assert r.demos() == ["demo_0", "demo_1"] and r.validate() == []
        assert np.array_equal(r.array("demo_0", "actions"), make_episode(5).actions)


def test_invalid_episode_collects_every_problem(tmp_path: Path) -> None:
    ep = make_episode(6)
    ep.rewards = ep.rewards[:5]  # length mismatch
    ep.obs["robot0_eef_pos"][0, 0] = np.inf  # Inf in obs
    assert ep.states is not None
    ep.states = ep.states[:, 0]  # wrong ndim
    ep.dones = np.full(6, 2)  # not 0/1
    ep.metadata["num_samples"] = 3  # reserved
    with RobomimicWriter(tmp_path / "a.hdf5", ENV_ARGS) as w:
        with pytest.raises(InvalidEpisodeError) as info:
            w.add_episode(ep)
        text = " | ".join(info.value.problems)
        for part in ("length mismatch", "obs/robot0_eef_pos: contains NaN or Inf", "states: ndim 1", "0/1", "reserved"):
            assert part in text
        with pytest.raises(InvalidEpisodeError, match="empty episode"):
            w.add_episode(EpisodeRecord(obs={"x": np.zeros((0, 2))}, actions=np.zeros((0, 7)), rewards=np.zeros(0), dones=np.zeros(0)))
        with pytest.raises(InvalidEpisodeError, match="ndim 1"):
            w.add_episode(EpisodeRecord(obs={"x": np.zeros((3, 2))}, actions=np.zeros(3), rewards=np.zeros(3), dones=np.zeros(3)))
        with pytest.raises(InvalidEpisodeError, match="JSON"):
            w.add_episode(make_episode(3, metadata={"arr": np.zeros(2)}))
        assert w.demos() == [] and w.total == 0


def test_set_data_attr(tmp_path):
    path = tmp_path / "a.hdf5"
    with RobomimicWriter(path, ENV_ARGS) as w:
        w.add_episode(make_episode())
        w.set_data_attr("dq_collection", json.dumps({"kept": 1}))
        w.set_data_attr("n_runs", 3)
        for bad in ("total", "env_args", "dq_format", "a/b"):
            with pytest.raises(ValueError):
                w.set_data_attr(bad, "x")
        with pytest.raises(TypeError):
            w.set_data_attr("flag", True)
    with RobomimicReader(path) as r:
        assert json.loads(r.data_attrs["dq_collection"]) == {"kept": 1} and r.data_attrs["n_runs"] == 3
        assert r.total == 12


def test_step_field_rules_cover_every_optional_array_of_the_record() -> None:
    """A per-step field added to EpisodeRecord without a storage rule would be silently dropped."""
    import dataclasses

    from dq_datasets.hdf5.writer import STEP_FIELD_RULES

    others = {"obs", "next_obs", "actions", "model_file", "seed", "metadata"}
    assert {r.name for r in STEP_FIELD_RULES} == {f.name for f in dataclasses.fields(EpisodeRecord)} - others
    assert [r.name for r in STEP_FIELD_RULES if r.required] == ["rewards", "dones"]


def test_stored_kinds_convert_and_refuse_as_documented() -> None:
    from dq_datasets.hdf5 import prepare_episode

    base = dict(obs={"x": np.zeros((3, 1))}, actions=np.zeros((3, 2), np.float32), rewards=np.array([0, 0, 1]),
                dones=np.array([0.0, 0.0, 1.0]), successes=np.array([False, True, True]), task_stages=np.array([True, False, True]))
    (data, attrs), problems = prepare_episode(EpisodeRecord(**base))  # type: ignore[arg-type]
    assert problems == []
    assert data["actions"].dtype == np.float64 and data["rewards"].dtype == np.float64
    assert data["dones"].dtype == np.int64 and data["dones"].tolist() == [0, 0, 1]  # 0.0/1.0 floats are fine for dones
    assert data["successes"].dtype == np.bool_  # bool kept
    assert data["task_stages"].dtype == np.int64 and data["task_stages"].tolist() == [1, 0, 1]  # bool -> int64
    assert int(attrs["num_samples"]) == 3
    (data, _), problems = prepare_episode(EpisodeRecord(**{**base, "successes": np.array([0, 1, 1], np.uint8)}))  # type: ignore[arg-type]
    assert problems == [] and data["successes"].dtype == np.int64
    bad = {**base, "successes": np.array([0.0, 1.0, 1.0]), "task_stages": np.array([0.5, 1, 2]), "dones": np.array([0, 2, 1]),
           "states": np.array([[0.0], [np.nan], [1.0]])}
    (data, _), problems = prepare_episode(EpisodeRecord(**bad))  # type: ignore[arg-type]
    assert problems == ["dones: values must be 0/1, got [0, 1, 2]", "states: contains NaN or Inf",
                        "successes: dtype float64, expected integer or bool", "task_stages: dtype float64, expected integer or bool"]
    assert "successes" not in data and "task_stages" not in data
