"""A small LeRobot v3.0 folder as LeRobot lays one out (no DQ sidecar): ``meta/info.json``,
``meta/tasks.parquet``, ``meta/episodes/chunk-000/file-000.parquet``, ``data/chunk-000/file-000.parquet``
and, for camera features, AV1 video files written by DQ's own encoder
(:class:`dq_datasets.lerobot.video.VideoFiles`, LeRobot's codec defaults)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dq_datasets.lerobot.layout import DATA_PATH, DEFAULT_FEATURES, EPISODES_PATH, column
from dq_datasets.lerobot.video import VideoFiles, episode_columns, video_info
from dq_datasets.lerobot.write import write_tasks


def write_folder(root: Path, episodes: list[np.ndarray], names: list[str], *, fps: int, robot_type: str,
                 cameras: dict[str, list[np.ndarray]] | None = None, task: str = "fold the cloth") -> Path:
    """``episodes``: per episode a ``(T, D)`` array stored as both ``action`` and
    ``observation.state`` (float32, columns ``names``); ``cameras``: feature name -> per episode
    uint8 ``(T, H, W, 3)`` frames, encoded into ``videos/``."""
    cameras = cameras or {}
    width = len(names)
    vec = {"dtype": "float32", "shape": [width], "names": list(names)}
    features: dict[str, dict] = {"action": vec, "observation.state": dict(vec)}
    videos = {k: VideoFiles(root, k, fps, 100.0, 1000) for k in cameras}
    rows, data = [], []
    start = 0
    for e, q in enumerate(episodes):
        n = len(q)
        row = {"episode_index": e, "tasks": [task], "length": n, "data/chunk_index": 0, "data/file_index": 0,
               "dataset_from_index": start, "dataset_to_index": start + n}
        for k, frames in cameras.items():
            row |= videos[k].add(frames[e])
        rows.append(row)
        data.append({"action": q.astype(np.float32), "observation.state": q.astype(np.float32),
                     "timestamp": (np.arange(n) / fps).astype(np.float32), "frame_index": np.arange(n),
                     "episode_index": np.full(n, e), "index": np.arange(start, start + n), "task_index": np.zeros(n, np.int64)})
        start += n
    for k, v in videos.items():
        v.close()
        assert v.first_path is not None
        h, w = cameras[k][0].shape[1:3]
        features[k] = {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                       "info": video_info(v.first_path)}
    features |= DEFAULT_FEATURES
    shapes = {"action": [width], "observation.state": [width]}
    table = pa.table({c: column(np.concatenate([d[c] for d in data]), shapes.get(c, [1])) for c in data[0]})
    path = root / DATA_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)
    eps = pa.Table.from_pylist(rows)
    eps = eps.append_column("meta/episodes/chunk_index", pa.array([0] * len(rows), pa.int64()))
    eps = eps.append_column("meta/episodes/file_index", pa.array([0] * len(rows), pa.int64()))
    path = root / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(eps, path)
    write_tasks(root, [task])
    info = {"codebase_version": "v3.0", "robot_type": robot_type, "total_episodes": len(episodes), "total_frames": start,
            "total_tasks": 1, "chunks_size": 1000, "data_files_size_in_mb": 100, "video_files_size_in_mb": 100, "fps": fps,
            "splits": {"train": f"0:{len(episodes)}"}, "data_path": DATA_PATH,
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4" if cameras else None,
            "features": features}
    (root / "meta/info.json").write_text(json.dumps(info, indent=2))
    assert all(c in eps.column_names for k in cameras for c in episode_columns(k))
    return root
