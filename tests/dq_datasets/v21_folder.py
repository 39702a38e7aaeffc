"""A LeRobot v2.1 folder written by hand from its documented layout (LeRobot 0.4 writes v3.0 only),
for the v2.1 reader's tests: one parquet file per episode, JSON-lines metadata, per-episode stats."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq


def _stats(x: np.ndarray) -> dict[str, list]:
    x = x.reshape(len(x), -1).astype(np.float64)
    return {"min": x.min(0).tolist(), "max": x.max(0).tolist(), "mean": x.mean(0).tolist(), "std": x.std(0).tolist(),
            "count": [len(x)]}


def write_v21(root: Path, episodes: list[np.ndarray], names: list[str], *, fps: int, robot_type: str,
              task: str = "pick the cube", chunks_size: int = 2) -> Path:
    """``episodes``: per episode a ``(T, D)`` array stored as both ``action`` and ``observation.state``."""
    width = episodes[0].shape[1]
    vec = {"dtype": "float32", "shape": [width], "names": list(names)}
    scalar = {"shape": [1], "names": None}
    features = {"action": vec, "observation.state": vec, "timestamp": {"dtype": "float32", **scalar},
                "frame_index": {"dtype": "int64", **scalar}, "episode_index": {"dtype": "int64", **scalar},
                "index": {"dtype": "int64", **scalar}, "task_index": {"dtype": "int64", **scalar}}
    (root / "meta").mkdir(parents=True)
    start = 0
    ep_lines, stat_lines = [], []
    for e, q in enumerate(episodes):
        n = len(q)
        cols = {"action": q.astype(np.float32), "observation.state": q.astype(np.float32),
                "timestamp": (np.arange(n) / fps).astype(np.float32), "frame_index": np.arange(n, dtype=np.int64),
                "episode_index": np.full(n, e, dtype=np.int64), "index": np.arange(start, start + n, dtype=np.int64),
                "task_index": np.zeros(n, dtype=np.int64)}
        arrays = {k: pa.array(list(v)) if v.ndim == 2 else pa.array(v) for k, v in cols.items()}
        path = root / f"data/chunk-{e // chunks_size:03d}/episode_{e:06d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.table(arrays), path)
        ep_lines.append({"episode_index": e, "tasks": [task], "length": n})
        stat_lines.append({"episode_index": e, "stats": {k: _stats(v) for k, v in cols.items()}})
        start += n
    info = {"codebase_version": "v2.1", "robot_type": robot_type, "total_episodes": len(episodes), "total_frames": start,
            "total_tasks": 1, "total_videos": 0, "total_chunks": (len(episodes) - 1) // chunks_size + 1,
            "chunks_size": chunks_size, "fps": fps, "splits": {"train": f"0:{len(episodes)}"},
            "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4", "features": features}
    (root / "meta/info.json").write_text(json.dumps(info, indent=2))
    (root / "meta/tasks.jsonl").write_text(json.dumps({"task_index": 0, "task": task}) + "\n")
    (root / "meta/episodes.jsonl").write_text("".join(json.dumps(x) + "\n" for x in ep_lines))
    (root / "meta/episodes_stats.jsonl").write_text("".join(json.dumps(x) + "\n" for x in stat_lines))
    return root


def write_calibration(path: Path, names: Sequence[str], range_min: float, range_max: float) -> Path:
    """A LeRobot calibration JSON at ``path`` giving every motor of ``names`` the range ``[range_min, range_max]`` (ticks)."""
    path.write_text(json.dumps({n: {"range_min": range_min, "range_max": range_max, "drive_mode": 0} for n in names}))
    return path
