"""import_lerobot: exact round trips through DQ's export, LeRobot-only datasets, and bad input."""

from __future__ import annotations

import json
import os
import shutil
import warnings
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from dq_cli.main import app
from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter
from dq_datasets.lerobot import UnsafePathError, UnsupportedVersionError, export_lerobot, import_lerobot
from dq_datasets.lerobot.testing import h5_snapshot, snapshot_diff, synth_square
from dq_datasets.schema import EpisodeRecord, MalformedDatasetError
from tests.h5nodes import h5_dataset, h5_group


@pytest.fixture(scope="module")
def src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("src") / "square.hdf5"
    synth_square(path, demos=6, steps=15, jitter=0.3, image=(6, 8))
    with h5py.File(path, "a") as f:  # what dq collect adds, and a foreign attribute type
        f["data"].attrs["dq_collection"] = json.dumps({"preset": "square-mh", "kept": 6})
        f["data"].attrs["float32_attr"] = np.float32(0.25)
    return path


@pytest.fixture(scope="module")
def exported(src: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("exp") / "lerobot"
    export_lerobot(src, out, images_as="png")
    return out


def _roundtrip(src: Path, tmp: Path, **kw) -> list[str]:
    export_lerobot(src, tmp / "lr", **{"images_as": "png", **kw})
    report = import_lerobot(tmp / "lr", tmp / "back.hdf5")
    assert report.exact and report.lacks == []
    return snapshot_diff(h5_snapshot(src), h5_snapshot(tmp / "back.hdf5"))


def test_roundtrip_is_exact(src: Path, tmp_path: Path) -> None:
    assert _roundtrip(src, tmp_path) == []


@pytest.mark.parametrize("kw", [{"precision": "float32"}, {"images": False}, {"data_files_size_in_mb": 0.005, "chunks_size": 2},
                                {"state_keys": ["robot0_joint_pos", "robot0_eef_quat_site"], "env_state_key": None}])
def test_roundtrip_is_exact_with_options(src: Path, tmp_path: Path, kw: dict) -> None:
    assert _roundtrip(src, tmp_path, **kw) == []


def test_roundtrip_of_unusual_files(tmp_path: Path) -> None:
    """Demos starting at demo_1, gaps, no next_obs on one demo, next_obs that is not obs shifted,
    optional fields on some demos only, float32 obs, no masks."""
    path = tmp_path / "odd.hdf5"
    rng = np.random.default_rng(3)
    with RobomimicWriter(path, {"env_name": "Lift", "env_kwargs": {"control_freq": 20}}) as w:
        for i in range(4):
            t = 5 + i
            obs = {"robot0_eef_pos": rng.normal(size=(t, 3)), "robot0_eef_quat": rng.normal(size=(t, 4)),
                   "robot0_gripper_qpos": rng.normal(size=(t, 2)), "object": rng.normal(size=(t, 10)),
                   "flag": rng.integers(0, 2, (t, 1)).astype(np.int32)}
            nxt = None if i == 1 else {k: (rng.normal(size=v.shape) if i == 2 else np.concatenate([v[1:], v[-1:]])).astype(v.dtype)
                                        for k, v in obs.items()}
            w.add_episode(EpisodeRecord(obs=obs, next_obs=nxt, actions=rng.normal(size=(t, 7)), rewards=rng.normal(size=t),
                                        dones=np.zeros(t, int), states=rng.normal(size=(t, 9)) if i != 3 else None))
    with h5py.File(path, "a") as f:
        h5_group(f, "data").move("demo_0", "demo_1x")
        h5_group(f, "data").move("demo_3", "demo_7")
        h5_group(f, "data").move("demo_1x", "demo_10")
    assert _roundtrip(path, tmp_path) == []


def test_roundtrip_of_chunked_compressed_source(tmp_path: Path) -> None:
    """Datasets robomimic's tools may write gzip-compressed are read through HDF5, not by offset."""
    path = tmp_path / "gz.hdf5"
    synth_square(path, demos=2, steps=6)
    with h5py.File(path, "a") as f:
        for name in ("data/demo_0/obs/object", "data/demo_1/states"):
            values = h5_dataset(f, name)[()]
            del f[name]
            f.create_dataset(name, data=values, compression="gzip", chunks=True)
    assert _roundtrip(path, tmp_path) == []


def test_export_with_demo_selection_imports_those(src: Path, tmp_path: Path) -> None:
    export_lerobot(src, tmp_path / "lr", ["demo_4", "demo_1"], images_as="png")
    import_lerobot(tmp_path / "lr", tmp_path / "back.hdf5")
    with RobomimicReader(tmp_path / "back.hdf5") as b, RobomimicReader(src) as a:
        assert b.demos() == ["demo_1", "demo_4"] and b.mask("train") == ["demo_1", "demo_4"]  # the filter key's own order
        assert np.array_equal(a.array("demo_4", "states"), b.array("demo_4", "states"))


def test_lerobot_only_dataset(exported: Path, src: Path, tmp_path: Path) -> None:
    """Without the sidecar: what LeRobot has is kept, what it lacks is reported."""
    plain = tmp_path / "plain"
    shutil.copytree(exported, plain)
    shutil.rmtree(plain / "meta/dq")
    report = import_lerobot(plain, tmp_path / "native.hdf5")
    assert not report.exact and any("states" in x for x in report.lacks) and any("model_file" in x for x in report.lacks)
    with RobomimicReader(tmp_path / "native.hdf5") as b, RobomimicReader(src) as a:
        assert b.demos() == [f"demo_{i}" for i in range(6)]
        # the state and environment-state columns are named per obs key: split back into those keys
        assert b.obs_keys("demo_0") == ["agentview_image", "object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]
        for k in ("object", "robot0_eef_pos", "robot0_gripper_qpos"):
            assert np.array_equal(b.array("demo_2", f"obs/{k}"), a.array("demo_2", f"obs/{k}"))
        assert b.filter_keys() == ["train"] and b.mask("train") == b.demos()  # info.json's split "train": "0:6"
        assert np.array_equal(b.array("demo_2", "actions"), a.array("demo_2", "actions"))
        assert np.array_equal(b.array("demo_2", "obs/agentview_image"), a.array("demo_2", "obs/agentview_image"))
        assert b.metadata("demo_0")["task"].startswith("Pick up the square nut")
        assert not b.has("demo_0", "states") and b.obs_keys("demo_0", "next_obs") == []
    ignored = import_lerobot(exported, tmp_path / "nosidecar.hdf5", use_sidecar=False)
    assert not ignored.exact


def test_env_args_carried_in_info_json(exported: Path, src: Path, tmp_path: Path) -> None:
    """A folder without the sidecar takes robomimic env_args from meta/info.json; bad ones are refused."""
    from dq_datasets.lerobot.reader import LeRobotReader

    plain = tmp_path / "plain"
    shutil.copytree(exported, plain)
    shutil.rmtree(plain / "meta/dq")
    info = json.loads((plain / "meta/info.json").read_text())
    with RobomimicReader(src) as a:
        env_args = a.env_args
    for value in (env_args, json.dumps(env_args)):  # an object or robomimic's JSON text
        (plain / "meta/info.json").write_text(json.dumps({**info, "env_args": value}))
        with LeRobotReader(plain) as r:
            assert r.env_args == env_args and r.task.env_name == "NutAssemblySquare" and not r.exact
    for bad in ("{not json", ["NutAssemblySquare"]):
        (plain / "meta/info.json").write_text(json.dumps({**info, "env_args": bad}))
        with pytest.raises(MalformedDatasetError, match="env_args") as err:
            LeRobotReader(plain)
        assert err.value.field == "meta/info.json:env_args" and str(plain) in str(err.value)


def _copy(exported: Path, tmp: Path) -> Path:
    bad = tmp / "bad"
    shutil.copytree(exported, bad)
    return bad


def _edit_info(root: Path, **changes) -> None:
    info = json.loads((root / "meta/info.json").read_text())
    info.update(changes)
    (root / "meta/info.json").write_text(json.dumps(info))


def _rewrite(path: Path, column: str, values: list) -> None:
    table = pq.read_table(path)
    i = table.column_names.index(column)
    pq.write_table(table.set_column(i, column, pa.array(values, table.schema.field(column).type)), path)


@pytest.mark.parametrize("case", ["no_info", "no_tasks", "no_episodes", "no_data", "bad_json"])
def test_missing_meta_files(exported: Path, tmp_path: Path, case: str) -> None:
    bad = _copy(exported, tmp_path)
    target = {"no_info": "meta/info.json", "no_tasks": "meta/tasks.parquet", "no_episodes": "meta/episodes",
              "no_data": "data/chunk-000/file-000.parquet", "bad_json": "meta/info.json"}[case]
    if case == "bad_json":
        (bad / target).write_text("{not json")
    elif (bad / target).is_dir():
        shutil.rmtree(bad / target)
    else:
        (bad / target).unlink()
    with pytest.raises(MalformedDatasetError) as err:
        import_lerobot(bad, tmp_path / "out.hdf5")
    assert err.value.field is not None and target.split("/")[1] in err.value.field
    assert not (tmp_path / "out.hdf5").exists()


def test_a_v3_folder_that_says_v21_is_refused_naming_what_it_lacks(exported: Path, tmp_path: Path) -> None:
    bad = _copy(exported, tmp_path)
    _edit_info(bad, codebase_version="v2.1")  # read as v2.1: its JSON-lines metadata are missing
    with pytest.raises(MalformedDatasetError, match="v2.1 folder keeps it in meta") as exc:
        import_lerobot(bad, tmp_path / "out.hdf5")
    assert exc.value.field == "meta/tasks.jsonl"
    _edit_info(bad, codebase_version="v4.0")
    with pytest.raises(UnsupportedVersionError, match="v3.0"):
        import_lerobot(bad, tmp_path / "out.hdf5")


def test_parquet_without_footer(exported: Path, tmp_path: Path) -> None:
    bad = _copy(exported, tmp_path)
    data = bad / "data/chunk-000/file-000.parquet"
    data.write_bytes(data.read_bytes()[:-100])  # what a LeRobot writer without finalize() leaves
    with pytest.raises(MalformedDatasetError, match="footer"):
        import_lerobot(bad, tmp_path / "out.hdf5")
    assert not (tmp_path / "out.hdf5").exists()
    eps = bad / "meta/episodes/chunk-000/file-000.parquet"
    eps.write_bytes(eps.read_bytes()[:-50])
    with pytest.raises(MalformedDatasetError, match="footer"):
        import_lerobot(bad, tmp_path / "out.hdf5")


@pytest.mark.parametrize("template", ["../outside/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
                                      "/etc/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
                                      "data/{secret}/file-{file_index:03d}.parquet"])
def test_path_templates_that_escape(exported: Path, tmp_path: Path, template: str) -> None:
    bad = _copy(exported, tmp_path)
    _edit_info(bad, data_path=template)
    with pytest.raises(MalformedDatasetError) as err:
        import_lerobot(bad, tmp_path / "out.hdf5")
    assert isinstance(err.value, UnsafePathError) or "unknown fields" in str(err.value)


def test_symlink_escape(exported: Path, tmp_path: Path) -> None:
    bad = _copy(exported, tmp_path)
    outside = tmp_path / "elsewhere"
    shutil.move(bad / "data", outside)
    os.symlink(outside, bad / "data")
    with pytest.raises(UnsafePathError):
        import_lerobot(bad, tmp_path / "out.hdf5")


@pytest.mark.parametrize("column,change", [("dataset_from_index", lambda v: [v[0] + 1] + v[1:]),
                                           ("dataset_to_index", lambda v: v[:-1] + [v[-1] + 5]),
                                           ("length", lambda v: [v[0] - 1] + v[1:]),
                                           ("episode_index", lambda v: [v[0] + 7] + v[1:])])
def test_inconsistent_index_ranges(exported: Path, tmp_path: Path, column: str, change) -> None:
    bad = _copy(exported, tmp_path)
    path = bad / "meta/episodes/chunk-000/file-000.parquet"
    _rewrite(path, column, change(pq.read_table(path).column(column).to_pylist()))
    with pytest.raises(MalformedDatasetError, match="inconsistent index ranges"):
        import_lerobot(bad, tmp_path / "out.hdf5")
    assert not (tmp_path / "out.hdf5").exists()


def test_data_rows_that_do_not_match_the_episode_table(exported: Path, tmp_path: Path) -> None:
    bad = _copy(exported, tmp_path)
    path = bad / "data/chunk-000/file-000.parquet"
    idx = pq.read_table(path).column("index").to_pylist()
    _rewrite(path, "index", [i + 1 for i in idx])
    with pytest.raises(MalformedDatasetError, match="index column"):
        import_lerobot(bad, tmp_path / "out.hdf5")
    assert sorted(os.listdir(tmp_path)) == ["bad"]


def test_stale_totals_in_info_json_are_noted_not_refused(src: Path, exported: Path, tmp_path: Path) -> None:
    stale = _copy(exported, tmp_path)
    _edit_info(stale, total_frames=3, total_episodes=99)  # a copy that kept the full set's info.json
    report = import_lerobot(stale, tmp_path / "out.hdf5")
    assert any("total_frames 3: read as meta/episodes says" in n for n in report.notes)
    assert any("total_episodes 99" in n for n in report.notes)
    with RobomimicReader(tmp_path / "out.hdf5") as r, RobomimicReader(src) as s:
        assert r.demos() == s.demos()


@pytest.mark.parametrize("bad_value", [float("nan"), 0.5, 2.0**70])
@pytest.mark.parametrize("use_sidecar", [True, False])
def test_integer_field_edited_to_values_it_cannot_hold(exported: Path, tmp_path: Path, bad_value: float,
                                                       use_sidecar: bool) -> None:
    """A float ``next.done`` column with NaN, a fraction or an overflow is refused by name, never
    cast to junk (numpy's cast gives an arbitrary integer and only a RuntimeWarning)."""
    bad = _copy(exported, tmp_path)
    path = bad / "data/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    done = np.asarray(table.column("next.done").to_pylist(), dtype=np.float64)
    done[3] = bad_value
    i = table.column_names.index("next.done")
    pq.write_table(table.set_column(i, "next.done", pa.array(done, pa.float64())), path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "invalid value encountered in cast"
        with pytest.raises(MalformedDatasetError, match="next.done") as info:
            import_lerobot(bad, tmp_path / "out.hdf5", use_sidecar=use_sidecar)
    assert "episode 0" in str(info.value) and str(bad) in str(info.value)
    assert not (tmp_path / "out.hdf5").exists()


def test_edited_dataset_with_stale_sidecar(exported: Path, tmp_path: Path) -> None:
    bad = _copy(exported, tmp_path)
    car = json.loads((bad / "meta/dq/sidecar.json").read_text())
    car["episodes"] = car["episodes"][:-1]
    (bad / "meta/dq/sidecar.json").write_text(json.dumps(car))
    with pytest.raises(MalformedDatasetError, match="no-sidecar"):
        import_lerobot(bad, tmp_path / "out.hdf5")
    assert not import_lerobot(bad, tmp_path / "out.hdf5", use_sidecar=False).exact


def test_cli_export_and_import(src: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["export", "lerobot", str(src), str(tmp_path / "lr"), "--mask", "train"])
    assert res.exit_code == 0, res.output
    assert "5 episodes" in res.output
    res = runner.invoke(app, ["import", "lerobot", str(tmp_path / "lr"), str(tmp_path / "back.hdf5")])
    assert res.exit_code == 0 and "exact" in res.output, res.output
    res = runner.invoke(app, ["import", "lerobot", str(tmp_path / "lr"), str(tmp_path / "back.hdf5")])
    assert res.exit_code == 1 and "exists" in res.output
    res = runner.invoke(app, ["export", "lerobot", str(src), str(tmp_path / "x"), "--state-key", "nope"])
    assert res.exit_code == 1 and "nope" in res.output


@pytest.mark.parametrize("masks, says", [({"a/b": [0]}, "filter key name 'a/b'"), ({"train": ["0"]}, "indices"),
                                          ({"train": [10_000]}, "past the last"), ({"train": [0, 0]}, "twice")])
def test_filter_keys_of_a_folder_are_the_folders_fault(exported: Path, tmp_path: Path, masks: dict, says: str) -> None:
    """A bad filter key in the sidecar is a malformed dataset (file and field named), not a caller error."""
    bad = _copy(exported, tmp_path)
    car = json.loads((bad / "meta/dq/sidecar.json").read_text())
    car["masks"] = masks
    (bad / "meta/dq/sidecar.json").write_text(json.dumps(car))
    with pytest.raises(MalformedDatasetError, match=says) as info:
        import_lerobot(bad, tmp_path / "out.hdf5")
    assert str(bad) in str(info.value) and "sidecar.json:masks" in str(info.value)
    assert not (tmp_path / "out.hdf5").exists()
