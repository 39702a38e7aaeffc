"""export_lerobot: the LeRobot v3.0 layout it writes, checked on the files with pyarrow."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dq_datasets.hdf5 import RobomimicReader
from dq_datasets.lerobot import export_lerobot
from dq_datasets.lerobot import export as export_mod
from dq_datasets.lerobot.layout import STAT_KEYS
from dq_datasets.lerobot.testing import synth_square
from dq_datasets.schema import MalformedDatasetError, MissingFieldError
from tests.h5nodes import h5_group

STATE_KEYS = ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]


@pytest.fixture(scope="module")
def src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("src") / "square.hdf5"
    synth_square(path, demos=5, steps=20, jitter=0.2, image=(8, 10))
    return path


@pytest.fixture(scope="module")
def out(src: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("out") / "lerobot"
    export_lerobot(src, path, images_as="png")
    return path


def _expected(src: Path) -> dict[str, np.ndarray]:
    with RobomimicReader(src) as r:
        demos = r.demos()
        cat = lambda f: np.concatenate([f(d) for d in demos])  # noqa: E731
        return {
            "observation.state": cat(lambda d: np.concatenate([r.array(d, f"obs/{k}") for k in STATE_KEYS], axis=1)),
            "observation.environment_state": cat(lambda d: r.array(d, "obs/object")),
            "action": cat(lambda d: r.array(d, "actions")),
            "next.reward": cat(lambda d: r.array(d, "rewards")),
            "next.done": cat(lambda d: r.array(d, "dones").astype(bool)),
            "lengths": np.array([r.num_samples(d) for d in demos]),
        }


def test_info_json(out: Path, src: Path) -> None:
    info = json.loads((out / "meta/info.json").read_text())
    lengths = _expected(src)["lengths"]
    assert list(info) == ["codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size",
                          "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits", "data_path", "video_path", "features"]
    assert info["codebase_version"] == "v3.0" and info["fps"] == 20 and info["robot_type"] == "Panda"
    assert info["total_episodes"] == 5 and info["total_frames"] == int(lengths.sum()) and info["total_tasks"] == 1
    assert info["splits"] == {"train": "0:5"} and info["video_path"] is None
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    feats = info["features"]
    assert list(feats) == ["observation.state", "observation.environment_state", "observation.images.agentview", "action",
                           "next.reward", "next.done", "timestamp", "frame_index", "episode_index", "index", "task_index"]
    state = feats["observation.state"]
    assert state["dtype"] == "float64" and state["shape"] == [3 + 4 + 2 + 14] and len(state["names"]) == 23
    assert state["names"][:4] == ["robot0_eef_pos.x", "robot0_eef_pos.y", "robot0_eef_pos.z", "robot0_eef_quat.qx"]
    assert feats["observation.images.agentview"] == {"dtype": "image", "shape": [8, 10, 3], "names": ["height", "width", "channels"]}
    assert feats["next.done"]["dtype"] == "bool" and feats["timestamp"]["dtype"] == "float32"
    assert not any("/" in name for name in feats)


def test_data_parquet_values_are_exact(out: Path, src: Path) -> None:
    table = pq.read_table(out / "data/chunk-000/file-000.parquet")
    exp = _expected(src)
    state_type = table.schema.field("observation.state").type
    assert pa.types.is_fixed_size_list(state_type) and state_type.list_size == 23 and state_type.value_type == pa.float64()
    assert str(table.schema.field("next.reward").type) == "double" and str(table.schema.field("next.done").type) == "bool"
    assert str(table.schema.field("observation.images.agentview").type) == "struct<bytes: binary, path: string>"
    assert b"huggingface" in table.schema.metadata
    for name in ("observation.state", "observation.environment_state", "action"):
        got = np.stack(table.column(name).to_numpy(zero_copy_only=False))
        assert got.dtype == np.float64 and got.tobytes() == exp[name].tobytes(), name
    assert table.column("next.reward").to_numpy().tobytes() == exp["next.reward"].tobytes()
    assert (table.column("next.done").to_numpy(zero_copy_only=False) == exp["next.done"]).all()
    lengths = exp["lengths"]
    frame = np.concatenate([np.arange(n) for n in lengths])
    assert (table.column("frame_index").to_numpy() == frame).all()
    assert (table.column("index").to_numpy() == np.arange(lengths.sum())).all()
    assert (table.column("episode_index").to_numpy() == np.repeat(np.arange(5), lengths)).all()
    assert table.column("timestamp").to_numpy().tobytes() == (frame / 20).astype(np.float32).tobytes()
    assert (table.column("task_index").to_numpy() == 0).all()


def test_episodes_parquet(out: Path, src: Path) -> None:
    table = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet")
    feats = json.loads((out / "meta/info.json").read_text())["features"]
    stats_cols = [f"stats/{f}/{s}" for f in feats for s in STAT_KEYS]
    assert table.column_names == ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
                                  "dataset_from_index", "dataset_to_index", *stats_cols, "meta/episodes/chunk_index", "meta/episodes/file_index"]
    lengths = _expected(src)["lengths"]
    ends = np.cumsum(lengths)
    assert table.column("length").to_pylist() == lengths.tolist()
    assert table.column("dataset_from_index").to_pylist() == (ends - lengths).tolist()
    assert table.column("dataset_to_index").to_pylist() == ends.tolist()
    assert table.column("tasks").to_pylist() == [["Pick up the square nut and place it on the square peg."]] * 5
    assert np.array(table.column("stats/observation.images.agentview/mean")[0].as_py()).shape == (3, 1, 1)
    assert table.column("stats/index/min").to_pylist()[1] == [int(lengths[0])]


def test_stats_json(out: Path, src: Path) -> None:
    stats = json.loads((out / "meta/stats.json").read_text())
    exp = _expected(src)
    for name in ("observation.state", "action", "next.reward"):
        x = exp[name].reshape(len(exp[name]), -1)
        assert set(stats[name]) == set(STAT_KEYS)
        assert np.allclose(stats[name]["mean"], x.mean(0)) and np.allclose(stats[name]["std"], x.std(0))
        assert stats[name]["min"] == x.min(0).tolist() and stats[name]["count"] == [len(x)]
        q = np.quantile(x, [0.01, 0.1, 0.5, 0.9, 0.99], axis=0, method="inverted_cdf")
        assert np.allclose([stats[name][k] for k in ("q01", "q10", "q50", "q90", "q99")], q)
    img = np.array(stats["observation.images.agentview"]["mean"])
    assert img.shape == (3, 1, 1) and ((img > 0.4) & (img < 0.6)).all()
    assert stats["next.done"]["max"] == [True]


def test_tasks_parquet(out: Path) -> None:
    tasks = pd.read_parquet(out / "meta/tasks.parquet")
    assert list(tasks.index) == ["Pick up the square nut and place it on the square peg."]
    assert tasks["task_index"].tolist() == [0]


def test_sidecar_holds_what_lerobot_lacks(out: Path) -> None:
    car = json.loads((out / "meta/dq/sidecar.json").read_text())
    assert [e["demo"] for e in car["episodes"]] == [f"demo_{i}" for i in range(5)]
    assert car["masks"] == {"better": [2], "train": [0, 1, 2, 3], "valid": [4]}
    assert json.loads(car["env_args"])["env_kwargs"]["control_freq"] == 20
    assert car["episodes"][1]["metadata"]["wrapper"] == {"noise": "gaussian", "sigma": [0.1, 0.2]}
    assert {"states", "executed_actions", "obs/robot0_joint_pos"} <= set(car["steps"])
    assert (out / "meta/dq/model_files.parquet").exists() and (out / "meta/dq/last_next_obs.parquet").exists()


def test_file_size_and_chunk_limits(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "split"
    r = export_lerobot(src, out, data_files_size_in_mb=0.01, chunks_size=2)
    files = sorted(p.relative_to(out).as_posix() for p in (out / "data").rglob("*.parquet"))
    assert r.data_files == len(files) == 5  # every ~20-frame episode (~20 KB) needs its own 10 KB file
    assert files[:3] == ["data/chunk-000/file-000.parquet", "data/chunk-000/file-001.parquet", "data/chunk-001/file-000.parquet"]
    eps = pa.concat_tables([pq.read_table(p) for p in sorted((out / "meta/episodes").rglob("*.parquet"))])
    assert eps.column("episode_index").to_pylist() == list(range(5))
    assert list(zip(eps.column("data/chunk_index").to_pylist(), eps.column("data/file_index").to_pylist())) == [
        (0, 0), (0, 1), (1, 0), (1, 1), (2, 0)]
    assert sorted(p.relative_to(out / "meta/dq/steps").as_posix() for p in (out / "meta/dq/steps").rglob("*.parquet")) == [
        f[len("data/"):] for f in files]


def test_selection_mask_and_demos(src: Path, tmp_path: Path) -> None:
    r = export_lerobot(src, tmp_path / "m", mask="train")
    assert r.episodes == 4
    r = export_lerobot(src, tmp_path / "v", ["demo_3", "demo_1"])
    car = json.loads((tmp_path / "v/meta/dq/sidecar.json").read_text())
    assert [e["demo"] for e in car["episodes"]] == ["demo_3", "demo_1"]
    assert car["masks"]["train"] == [1, 0] and car["masks"]["valid"] == []
    with pytest.raises(KeyError, match="demo_99"):
        export_lerobot(src, tmp_path / "x", ["demo_99"])
    with pytest.raises(KeyError, match="nope"):
        export_lerobot(src, tmp_path / "y", mask="nope")
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_options(src: Path, tmp_path: Path) -> None:
    r = export_lerobot(src, tmp_path / "f32", precision="float32", task="do it", fps=10, state_keys=["robot0_eef_pos"], images=False)
    info = json.loads((tmp_path / "f32/meta/info.json").read_text())
    assert info["fps"] == 10 and info["features"]["action"]["dtype"] == "float32"
    assert "observation.images.agentview" not in info["features"] and "obs/agentview_image" in r.sidecar_columns
    assert "obs/robot0_eef_pos" in r.sidecar_columns  # float64 original kept beside the float32 copy
    assert list(pd.read_parquet(tmp_path / "f32/meta/tasks.parquet").index) == ["do it"]


def test_bad_input(src: Path, tmp_path: Path) -> None:
    with pytest.raises(MissingFieldError, match="nope"):
        export_lerobot(src, tmp_path / "a", state_keys=["nope"])
    with pytest.raises(MalformedDatasetError, match="float vector"):
        export_lerobot(src, tmp_path / "b", state_keys=["agentview_image"])
    noctl = tmp_path / "noctl.hdf5"
    synth_square(noctl, demos=1, steps=3, env_args={"env_name": "Lift", "type": 1, "env_kwargs": {}})
    with pytest.raises(MalformedDatasetError, match="control_freq"):
        export_lerobot(noctl, tmp_path / "c")
    export_lerobot(noctl, tmp_path / "c", fps=5)
    with pytest.raises(FileExistsError):
        export_lerobot(noctl, tmp_path / "c", fps=5)
    with pytest.raises(ValueError, match="precision"):
        export_lerobot(src, tmp_path / "d", precision="float16")  # type: ignore[arg-type]
    assert sorted(os.listdir(tmp_path)) == ["c", "noctl.hdf5"]


@pytest.mark.parametrize("change", ["rename", "extra", "drop_next"])
def test_demos_with_different_keys(tmp_path: Path, change: str) -> None:
    path = tmp_path / "mixed.hdf5"
    synth_square(path, demos=3, steps=5)
    with h5py.File(path, "a") as f:
        grp = h5_group(f, "data/demo_2")
        if change == "rename":
            grp.move("obs/object", "obs/objekt")
        elif change == "extra":
            grp["obs/extra"] = np.zeros((5, 1))
        else:
            del grp["next_obs/object"]
    with pytest.raises(MalformedDatasetError) as err:
        export_lerobot(path, tmp_path / "out")
    assert err.value.demo == "demo_2"
    assert not (tmp_path / "out").exists()


def test_interrupted_export_leaves_nothing(src: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    real = export_mod._Exporter.process

    def failing(self, *args):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, *args)

    monkeypatch.setattr(export_mod._Exporter, "process", failing)
    with pytest.raises(KeyboardInterrupt):
        export_lerobot(src, tmp_path / "out")
    assert os.listdir(tmp_path) == []
    monkeypatch.undo()
    export_lerobot(src, tmp_path / "out")
    (tmp_path / "out" / "marker").write_text("old")
    export_lerobot(src, tmp_path / "out", overwrite=True)
    assert not (tmp_path / "out" / "marker").exists() and os.listdir(tmp_path) == ["out"]


def test_stale_temp_dirs_are_removed(src: Path, tmp_path: Path) -> None:
    stale = tmp_path / ".out.dq-tmp-999999999-deadbeef"
    stale.mkdir()
    export_lerobot(src, tmp_path / "out")
    assert os.listdir(tmp_path) == ["out"]


# ------------------------------------------------------------------ arrays declared and never written


def _declare_unwritten(path: Path, demo: str, steps: int, image: tuple[int, int], *, all_fields: bool) -> None:
    """Give ``demo`` an ``obs/agentview_image`` of ``steps`` frames that is declared, chunked and never
    written (the file stays tiny); with ``all_fields`` every per-step array becomes such a declaration.
    Every demo loses ``next_obs`` (the image is an obs key only) and the others get a written image."""
    with h5py.File(path, "r+") as h5:
        f: Any = h5  # raw h5py on purpose (a corrupt fixture); its item types are not declared
        for other in f["data"]:
            del f[f"data/{other}/next_obs"]
        g = f[f"data/{demo}"]
        if all_fields:
            for name in [n for n in g if n not in ("obs", "next_obs")] + [f"obs/{k}" for k in g["obs"]]:
                width, dtype = g[name].shape[1:], g[name].dtype
                del g[name]
                g.create_dataset(name, shape=(steps, *width), dtype=dtype, chunks=(1024, *width))
            g.attrs["num_samples"] = steps
        g["obs"].create_dataset("agentview_image", shape=(steps, *image, 3), dtype="u1", chunks=(1, *image, 3))
        for other in f["data"]:
            if other != demo:
                n = f[f"data/{other}/actions"].shape[0]
                f[f"data/{other}/obs"]["agentview_image"] = np.zeros((n, *image, 3), np.uint8)


@pytest.mark.parametrize("image", [(84, 84), (16, 16)])  # over / under the reader's per-array byte limit
def test_a_million_step_demo_the_file_does_not_hold_is_refused_up_front(tmp_path: Path, image: tuple[int, int]) -> None:
    import time

    path = tmp_path / "huge.hdf5"
    synth_square(path, demos=3, steps=12)
    _declare_unwritten(path, "demo_1", 1_000_000, image, all_fields=True)
    assert path.stat().st_size < 1_000_000
    t0 = time.perf_counter()
    with pytest.raises(MalformedDatasetError) as exc:
        export_lerobot(path, tmp_path / "out")
    assert time.perf_counter() - t0 < 10
    assert exc.value.demo == "demo_1" and str(path) in str(exc.value) and not (tmp_path / "out").exists()
    if image == (84, 84):
        assert exc.value.field == "obs/agentview_image" and "byte limit" in str(exc.value)
    else:
        assert exc.value.field == "states" and "never written" in str(exc.value)  # the first array over the limit
        assert "max_unwritten_bytes" in str(exc.value)


def test_an_image_array_written_in_part_is_refused_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "part.hdf5"
    synth_square(path, demos=3, steps=12)
    _declare_unwritten(path, "demo_2", 12, (8, 8), all_fields=False)
    with h5py.File(path, "r+") as h5:
        f: Any = h5
        f["data/demo_2/obs/agentview_image"][:5] = 7  # 5 of its 12 one-frame chunks
    with pytest.raises(MalformedDatasetError, match="stores 5 of them: 1344 bytes never written") as exc:
        export_lerobot(path, tmp_path / "out", max_unwritten_bytes=1000)
    assert (exc.value.demo, exc.value.field) == ("demo_2", "obs/agentview_image") and "max_unwritten_bytes" in str(exc.value)
    assert export_lerobot(path, tmp_path / "out").frames == 36  # a few fill-value frames: under the default limit
    with h5py.File(path, "r+") as h5:
        f: Any = h5
        f["data/demo_2/obs/agentview_image"][5:] = 7  # written whole: exported under any limit
    assert export_lerobot(path, tmp_path / "out2", max_unwritten_bytes=0).frames == 36
