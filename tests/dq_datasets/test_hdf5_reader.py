"""RobomimicReader on files built by hand the way robomimic's and robosuite's tools write them."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter
from dq_datasets.schema import EpisodeRecord, MissingFieldError

ENV_ARGS = {"env_name": "NutAssemblySquare", "env_version": "1.5.2", "type": 1, "env_kwargs": {"control_freq": 20}}


def robomimic_file(path: Path, lengths: tuple[int, ...] = (5, 3, 4)) -> Path:
    """As robomimic's dataset_states_to_obs / split_train_val write it."""
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        for i, T in enumerate(lengths):
            g = data.create_group(f"demo_{i}")
            g.attrs["num_samples"] = T
            g.attrs["model_file"] = "<mujoco/>"
            g.create_dataset("actions", data=rng.uniform(-1, 1, (T, 7)))
            g.create_dataset("states", data=rng.normal(size=(T, 45)))
            g.create_dataset("rewards", data=np.zeros(T))
            g.create_dataset("dones", data=np.r_[np.zeros(T - 1, dtype=np.int64), 1])
            for grp in ("obs", "next_obs"):
                g.create_dataset(f"{grp}/object", data=rng.normal(size=(T, 14)))
                g.create_dataset(f"{grp}/robot0_eef_pos", data=rng.normal(size=(T, 3)))
        data.attrs["total"] = sum(lengths)
        data.attrs["env_args"] = json.dumps(ENV_ARGS, indent=4)
        f.create_dataset("mask/train", data=np.array(["demo_0", "demo_1"], dtype="S"))
        f.create_dataset("mask/valid", data=np.array(["demo_2"], dtype="S"))
    return path


def robosuite_file(path: Path, indices: tuple[int, ...] = (1, 2, 10), with_obs: bool = False) -> Path:
    """As robosuite's collect_human_demonstrations.py writes it (demo_1.., no env_args/total/masks)."""
    rng = np.random.default_rng(1)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs.update(date="2024-01-01", time="12:00:00", repository_version="1.5.2", env="NutAssemblySquare")
        data.attrs["env_info"] = json.dumps({"robots": ["Panda"]})
        for i in indices:
            g = data.create_group(f"demo_{i}")
            g.attrs["model_file"] = "<mujoco/>"
            g.attrs["ep_meta"] = json.dumps({"lang": "put the nut on the peg"})
            g.create_dataset("states", data=rng.normal(size=(6, 45)))
            g.create_dataset("actions", data=rng.uniform(-1, 1, (6, 7)))
            if with_obs:
                del g["states"]
                g.create_dataset("obs/object", data=rng.normal(size=(6, 14)))
                g.create_dataset("rewards", data=np.zeros(6))
                g.create_dataset("dones", data=np.zeros(6, dtype=np.int64))
    return path


def test_robomimic_style_file(tmp_path: Path) -> None:
    with RobomimicReader(robomimic_file(tmp_path / "rm.hdf5")) as r:
        assert r.demos() == ["demo_0", "demo_1", "demo_2"] and len(r) == 3 and "demo_1" in r
        assert r.env_args == ENV_ARGS and r.total == 12
        assert r.filter_keys() == ["train", "valid"] and r.mask("train") == ["demo_0", "demo_1"]
        assert r.num_samples("demo_0") == 5 and r.model_file("demo_0") == "<mujoco/>"
        assert r.metadata("demo_0") == {} and r.seed("demo_0") is None
        ep = r.episode("demo_1")
        assert isinstance(ep, EpisodeRecord) and ep.states is not None and ep.states.shape == (3, 45)
        assert set(ep.obs) == set(ep.next_obs or {}) == {"object", "robot0_eef_pos"}
        assert ep.executed_actions is None and ep.successes is None and ep.task_stages is None
        ds = r.dataset("demo_0", "obs/object")  # lazy: a handle, nothing read yet
        assert isinstance(ds, h5py.Dataset) and ds[1:3].shape == (2, 14)
        assert np.array_equal(r.array("demo_0", "obs/object"), ds[()])
        assert r.fields("demo_0")[:3] == ["actions", "dones", "next_obs/object"]
        assert r.validate() == []
        with pytest.raises(KeyError, match="demo_7"):
            r.num_samples("demo_7")
        with pytest.raises(MissingFieldError, match="executed_actions"):
            r.array("demo_0", "executed_actions")


def test_robosuite_collection_file(tmp_path: Path) -> None:
    path = robosuite_file(tmp_path / "rs.hdf5")
    with RobomimicReader(path) as r:
        assert r.demos() == ["demo_1", "demo_2", "demo_10"]  # numeric, not lexicographic
        assert r.env_args is None and r.total is None and r.filter_keys() == []
        assert r.data_attrs["env"] == "NutAssemblySquare"
        assert r.num_samples("demo_10") == 6 and r.obs_keys("demo_1") == []
        assert r.metadata("demo_1") == {"ep_meta": json.dumps({"lang": "put the nut on the peg"})}
        assert r.array("demo_2", "states").shape == (6, 45) and not r.has("demo_2", "next_obs/object")
        with pytest.raises(MissingFieldError, match="'rewards'") as info:
            r.episode("demo_1")
        assert info.value.demo == "demo_1" and "rs.hdf5" in str(info.value)
        assert r.validate() == []


def test_converted_file_without_states_or_next_obs(tmp_path: Path) -> None:
    path = robosuite_file(tmp_path / "rs.hdf5", indices=(1, 2), with_obs=True)
    with RobomimicReader(path) as r:
        ep = r.episode("demo_2")
        assert ep.states is None and ep.next_obs is None and list(ep.obs) == ["object"]
        with pytest.raises(MissingFieldError, match="nope"):
            r.episode("demo_1", keys=["nope"])


def test_reading_never_modifies_the_file(tmp_path: Path) -> None:
    path = robomimic_file(tmp_path / "rm.hdf5")
    with RobomimicWriter(tmp_path / "dq.hdf5", ENV_ARGS) as w:
        T = 4
        w.add_episode(EpisodeRecord(obs={"x": np.ones((T, 2))}, actions=np.zeros((T, 7)), rewards=np.zeros(T),
                                    dones=np.zeros(T), metadata={"a": [1]}))  # fmt: skip
    for p in (path, tmp_path / "dq.hdf5"):
        past = 1_600_000_000
        os.utime(p, (past, past))
        before = hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns
        with RobomimicReader(p) as r:
            for demo in r.demos():
                r.episode(demo) if r.has(demo, "rewards") else None
                r.metadata(demo)
            r.validate()
            [r.mask(k) for k in r.filter_keys()]
        r.close()  # safe twice
        assert (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns) == before


def test_many_demos_open_lazily(tmp_path: Path) -> None:
    path = tmp_path / "big.hdf5"
    with h5py.File(path, "w") as f:
        for i in range(300):
            f.create_dataset(f"data/demo_{i}/actions", data=np.zeros((2, 7)))
        f.create_dataset("data/demo_299/rewards", data=np.zeros(5))  # malformed, but not touched
    with RobomimicReader(path) as r:
        assert len(r.demos()) == 300 and r.demos()[-1] == "demo_299"
        assert r.num_samples("demo_3") == 2
        [problem] = r.validate(strict=False)
        assert "demo_299" in problem and "rewards" in problem and "length 5 != 2" in problem
        from dq_datasets.schema import LengthMismatchError

        with pytest.raises(LengthMismatchError) as err:  # typed: callers need not read the message
            r.array("demo_299", "actions")
        assert err.value.demo == "demo_299" and err.value.field == "rewards"
