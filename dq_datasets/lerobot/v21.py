"""LeRobot v2.1 folders, read directly (much of the hub is still v2.1).

v2.1 keeps one parquet file per episode (``data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet``),
one video file per episode and camera (``videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4``),
and its metadata as JSON lines: ``meta/episodes.jsonl`` (``episode_index``, ``tasks``, ``length``),
``meta/tasks.jsonl`` (``task_index``, ``task``) and ``meta/episodes_stats.jsonl`` (per-episode
``stats``). The frames of episode ``e`` are ``[sum of the earlier lengths, + length)`` of the
dataset's global ``index``; ``episode_chunk`` is ``episode_index // chunks_size``. This module turns
those into what :class:`~dq_datasets.lerobot.source.LeRobotSource` holds for a v3.0 folder, so every
reader above it is the same. LeRobot's own ``convert_dataset_v21_to_v30`` is the reference a test
compares against.

Some public v2.1 folders leave LeRobot's default features (``timestamp``, ``frame_index``,
``episode_index``, ``index``, ``task_index``) out of ``info.json``'s ``features``, and some of
their columns out of the data files. Such a folder is read: a column the data files have is
read as LeRobot's feature; one they lack is derived (:func:`default_columns`: ``frame_index``
and ``index`` from the episode lengths, ``episode_index`` from the episode, ``timestamp`` as
``frame_index / fps``, ``task_index`` from ``meta/episodes.jsonl``'s tasks), and the reader notes
which (:func:`lacking_note`). Data and video path templates may name the chunk
``{chunk_index}`` (as v3.0 does) instead of ``{episode_chunk}``: both are filled.

>>> template_values("v2.1", chunk=0, file=12)
{'episode_chunk': 0, 'chunk_index': 0, 'episode_index': 12}
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from dq_datasets.hdf5.layout import MAX_JSON_BYTES
from dq_datasets.schema import MalformedDatasetError

__all__ = ["V21_VERSIONS", "EPISODES_JSONL", "TASKS_JSONL", "EPISODES_STATS_JSONL", "read_jsonl", "template_values",
           "episode_rows", "tasks", "stats_from_episodes", "DERIVABLE", "lacking_note", "default_columns"]

V21_VERSIONS = ("v2.0", "v2.1")
EPISODES_JSONL = "meta/episodes.jsonl"
TASKS_JSONL = "meta/tasks.jsonl"
EPISODES_STATS_JSONL = "meta/episodes_stats.jsonl"
# The per-episode metadata of a v2.1 folder: far larger than info.json, still bounded.
_MAX_JSONL_BYTES = 64 * MAX_JSON_BYTES


def template_values(version: str, *, chunk: int, file: int) -> dict[str, int]:
    """The fields of the folder's path templates for the data (and video) file ``(chunk, file)``."""
    if version in V21_VERSIONS:
        return {"episode_chunk": chunk, "chunk_index": chunk, "episode_index": file}
    return {"chunk_index": chunk, "file_index": file}


def read_jsonl(root: Path, rel: str) -> list[dict[str, Any]]:
    """The JSON objects of ``root/rel``, one per non-empty line; a typed error naming the file and line."""
    path = root / rel
    if not path.is_file():
        raise MalformedDatasetError(str(root), "missing: a LeRobot v2.1 folder keeps it in meta/", field=rel)
    if path.stat().st_size > _MAX_JSONL_BYTES:
        raise MalformedDatasetError(str(root), f"{path.stat().st_size} bytes, over the {_MAX_JSONL_BYTES}-byte limit", field=rel)
    out = []
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MalformedDatasetError(str(root), f"unreadable ({exc})", field=rel) from exc
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except (ValueError, RecursionError) as exc:
            raise MalformedDatasetError(str(root), f"line {n}: not valid JSON ({exc})", field=rel) from exc
        if not isinstance(row, dict):
            raise MalformedDatasetError(str(root), f"line {n}: must be a JSON object", field=rel)
        out.append(row)
    return out


def tasks(root: Path) -> dict[int, str]:
    """``task_index -> task`` of ``meta/tasks.jsonl``."""
    out = {}
    for n, row in enumerate(read_jsonl(root, TASKS_JSONL), 1):
        if isinstance(row.get("task_index"), bool) or not isinstance(row.get("task_index"), int) or not isinstance(row.get("task"), str):
            raise MalformedDatasetError(str(root), f"row {n}: needs an int task_index and a task string", field=TASKS_JSONL)
        out[int(row["task_index"])] = row["task"]
    return out


def episode_rows(root: Path, info: dict[str, Any], video_keys: list[str]) -> list[dict[str, Any]]:
    """The rows of ``meta/episodes.jsonl`` in the v3.0 episode table's columns (``dataset_from_index``
    and ``dataset_to_index`` from the lengths, data and video chunk/file indices, ``from_timestamp`` 0)."""
    chunks = info.get("chunks_size")
    if isinstance(chunks, bool) or not isinstance(chunks, int) or chunks < 1:
        raise MalformedDatasetError(str(root), f"chunks_size {chunks!r} must be a positive int", field="meta/info.json")
    rows = read_jsonl(root, EPISODES_JSONL)
    for n, row in enumerate(rows, 1):
        for key in ("episode_index", "length"):
            if isinstance(row.get(key), bool) or not isinstance(row.get(key), int):
                raise MalformedDatasetError(str(root), f"row {n}: {key} {row.get(key)!r} must be an int", field=EPISODES_JSONL)
    rows.sort(key=lambda r: r["episode_index"])
    out, start = [], 0
    for row in rows:
        e, length = int(row["episode_index"]), int(row["length"])
        chunk = e // chunks
        r: dict[str, Any] = {"episode_index": e, "length": length, "dataset_from_index": start, "dataset_to_index": start + length,
                             "data/chunk_index": chunk, "data/file_index": e,
                             "tasks": [str(t) for t in row.get("tasks") or []]}
        for key in video_keys:
            r[f"videos/{key}/chunk_index"], r[f"videos/{key}/file_index"], r[f"videos/{key}/from_timestamp"] = chunk, e, 0.0
        out.append(r)
        start += length
    return out


def stats_from_episodes(root: Path) -> dict[str, dict[str, list[float]]] | None:
    """Per-feature ``min`` / ``max`` over every episode of ``meta/episodes_stats.jsonl`` (a v2.1 folder
    without ``meta/stats.json``); ``None`` where the file is absent or unusable."""
    try:
        rows = read_jsonl(root, EPISODES_STATS_JSONL)
    except MalformedDatasetError:
        return None
    lo: dict[str, np.ndarray] = {}
    hi: dict[str, np.ndarray] = {}
    for row in rows:
        for name, s in (row.get("stats") or {}).items():
            try:
                mn, mx = np.asarray(s["min"], dtype=np.float64).ravel(), np.asarray(s["max"], dtype=np.float64).ravel()
            except (KeyError, TypeError, ValueError):
                continue
            if name in lo and lo[name].shape == mn.shape and hi[name].shape == mx.shape:
                lo[name], hi[name] = np.minimum(lo[name], mn), np.maximum(hi[name], mx)
            elif name not in lo:
                lo[name], hi[name] = mn, mx
    return {k: {"min": lo[k].tolist(), "max": hi[k].tolist()} for k in lo} or None


# LeRobot's default features a v2.1 folder may lack, in the order LeRobot appends them; each can be
# derived from the episode table where the data files lack its column too.
DERIVABLE = ("timestamp", "frame_index", "episode_index", "index", "task_index")
_HOW = {"timestamp": "frame_index / fps", "frame_index": "the episode lengths", "episode_index": "the episode",
        "index": "the episode lengths", "task_index": f"{EPISODES_JSONL}'s tasks"}


def lacking_note(lacking: list[str], columns: list[str]) -> str:
    """The finding for default features ``lacking`` from ``info.json``; ``columns``: the first
    data file's column names (which of them the data has anyway)."""
    read = [k for k in lacking if k in columns]
    derived = [k for k in lacking if k not in columns]
    parts = [f"info.json's features lack LeRobot's default {lacking}"]
    if read:
        parts.append(f"{', '.join(read)} read from the data files' columns")
    if derived:
        parts.append("derived (absent from the data files): " + ", ".join(f"{k} from {_HOW[k]}" for k in derived))
    return "; ".join(parts)


def default_columns(table: pa.Table, lacking: list[str], *, episode: int, start: int, length: int, fps: float,
                    task_index: int) -> pa.Table:
    """``table`` (one episode's rows: v2.1 keeps one episode per file) with the ``lacking``
    default columns it does not have added, derived from the episode's place in the dataset."""
    frame = np.arange(length, dtype=np.int64)
    values = {"timestamp": (frame / fps).astype(np.float32), "frame_index": frame,
              "episode_index": np.full(length, episode, dtype=np.int64), "index": frame + start,
              "task_index": np.full(length, task_index, dtype=np.int64)}
    for name in lacking:
        if name not in table.column_names:
            table = table.append_column(name, pa.array(values[name]))
    return table
