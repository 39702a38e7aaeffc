"""A LeRobot v2.1 folder whose info.json lacks LeRobot's default features (public sets exist like
this, some also without the ``index`` / ``task_index`` columns): read from the columns the data
files have, the rest derived from the episode table, and noted."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dq_datasets.lerobot.layout import DEFAULT_FEATURES
from dq_datasets.lerobot.source import LeRobotSource
from dq_datasets.lerobot.reader import LeRobotReader
from dq_datasets.schema import MalformedDatasetError
from tests.dq_datasets.v21_folder import write_v21

NAMES = [f"j{i}" for i in range(4)]
LENGTHS = (7, 5, 9)
TASKS = ["pick the cube", "place the cube"]


def _episodes() -> list[np.ndarray]:
    return [np.arange(n * 4, dtype=np.float64).reshape(n, 4) / (10 + e) for e, n in enumerate(LENGTHS)]


def _strip(root: Path, columns: tuple[str, ...]) -> None:
    """Drop every default feature from info.json and ``columns`` from the data files; name the
    chunk ``{chunk_index}`` in the path templates (both as public v2.1 sets do)."""
    info = json.loads((root / "meta/info.json").read_text())
    info["features"] = {k: v for k, v in info["features"].items() if k not in DEFAULT_FEATURES}
    for key in ("data_path", "video_path"):
        info[key] = info[key].replace("{episode_chunk:03d}", "{chunk_index:03d}")
    (root / "meta/info.json").write_text(json.dumps(info))
    for f in sorted((root / "data").rglob("*.parquet")):
        t = pq.read_table(f)
        pq.write_table(t.drop_columns([c for c in columns if c in t.column_names]), f)


def _two_tasks(root: Path) -> None:
    """Episode 1 does the second task (meta/tasks.jsonl, meta/episodes.jsonl and its data file say so)."""
    f = root / "data/chunk-000/episode_000001.parquet"
    t = pq.read_table(f)
    i = t.column_names.index("task_index")
    pq.write_table(t.set_column(i, "task_index", pa.array(np.ones(t.num_rows, dtype=np.int64))), f)
    (root / "meta/tasks.jsonl").write_text("".join(json.dumps({"task_index": i, "task": t}) + "\n" for i, t in enumerate(TASKS)))
    rows = [json.loads(line) for line in (root / "meta/episodes.jsonl").read_text().splitlines()]
    rows[1]["tasks"] = [TASKS[1]]
    (root / "meta/episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


@pytest.fixture
def folders(tmp_path: Path) -> tuple[Path, Path]:
    full = write_v21(tmp_path / "full", _episodes(), NAMES, fps=10, robot_type="so101_follower", task=TASKS[0])
    lean = write_v21(tmp_path / "lean", _episodes(), NAMES, fps=10, robot_type="so101_follower", task=TASKS[0])
    for root in (full, lean):
        _two_tasks(root)
    return full, lean


def test_absent_columns_are_derived_from_the_episode_lengths(folders: tuple[Path, Path]) -> None:
    _, lean = folders
    _strip(lean, ("index", "task_index"))
    src = LeRobotSource(lean)
    assert src.lacking == list(DEFAULT_FEATURES)
    starts = np.cumsum((0, *LENGTHS))
    for (_, path, eps), start, n in zip(src.data_files(), starts, LENGTHS):
        part = src.episode_frames(pq.read_table(path), path, eps)[eps[0].index]
        assert part.column("index").to_pylist() == list(range(start, start + n))
        assert part.column("frame_index").to_pylist() == list(range(n))  # read: the file has it
        assert part.column("task_index").to_pylist() == [1 if eps[0].index == 1 else 0] * n
    note = " ".join(src.notes)
    assert "timestamp, frame_index, episode_index read from the data files' columns" in note
    assert "index from the episode lengths" in note and "task_index from meta/episodes.jsonl's tasks" in note


@pytest.mark.parametrize("dropped", [(), ("index", "task_index"), ("timestamp", "frame_index", "episode_index", "index", "task_index")])
def test_the_lean_folder_reads_as_the_complete_one(folders: tuple[Path, Path], dropped: tuple[str, ...]) -> None:
    full, lean = folders
    _strip(lean, dropped)
    with LeRobotReader(full) as a, LeRobotReader(lean) as b:
        assert a.demos() == b.demos() == ["demo_0", "demo_1", "demo_2"]
        for d in a.demos():
            ea, eb = a.episode(d), b.episode(d)
            np.testing.assert_array_equal(ea.actions, eb.actions)
            np.testing.assert_array_equal(ea.obs["state"], eb.obs["state"])
            assert ea.metadata == eb.metadata
        assert b.metadata("demo_1")["task"] == TASKS[1] and b.metadata("demo_2")["task"] == TASKS[0]
        assert any("lack LeRobot's default" in n for n in b.notes)
        assert not any("lack LeRobot's default" in n for n in a.notes)


def test_an_underivable_task_index_is_a_typed_error_naming_file_and_episode(folders: tuple[Path, Path]) -> None:
    _, lean = folders
    _strip(lean, ("task_index",))
    rows = [json.loads(line) for line in (lean / "meta/episodes.jsonl").read_text().splitlines()]
    rows[2]["tasks"] = ["a task tasks.jsonl does not list"]
    (lean / "meta/episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    with pytest.raises(MalformedDatasetError) as exc, LeRobotReader(lean) as r:
        r.episode("demo_2")
    assert exc.value.field == "data/chunk-001/episode_000002.parquet" and "episode 2" in str(exc.value)


def test_a_v30_folder_without_the_defaults_is_still_refused(folders: tuple[Path, Path]) -> None:
    _, lean = folders
    _strip(lean, ())
    info = json.loads((lean / "meta/info.json").read_text())
    info["codebase_version"] = "v3.0"
    (lean / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(MalformedDatasetError, match="lack LeRobot's default"):
        LeRobotSource(lean)
