"""Open a LeRobot v3.0 dataset folder with pyarrow and check it before anything is converted.

:class:`LeRobotSource` reads ``meta/info.json``, ``meta/tasks.parquet`` and the episode table,
and checks, raising a typed error (:class:`~dq_datasets.schema.MalformedDatasetError` or a
subclass) that names the folder and the file or field:

* missing meta files; ``codebase_version`` other than v3.0 or v2.0/v2.1
  (:class:`UnsupportedVersionError`; v2.x folders are read directly: :mod:`dq_datasets.lerobot.v21`,
  also those whose ``features`` lack LeRobot's defaults: :attr:`LeRobotSource.lacking`, noted);
* path templates that leave the dataset folder (:class:`UnsafePathError`);
* parquet files LeRobot never finished (no footer: a writer without ``finalize()``);
* episode index ranges that are not contiguous or do not match ``length``, and data rows that do
  not match their episode's range (:meth:`episode_frames`); ``total_episodes`` / ``total_frames``
  of ``info.json`` that disagree with a consistent episode table are only noted (:attr:`LeRobotSource.notes`).

Video files that are absent (a download of ``data/`` and ``meta/`` only) do not refuse the
folder: :attr:`LeRobotSource.missing_videos` lists them per feature, and readers skip that camera
and say so (:meth:`LeRobotSource.missing_video_note`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dq_datasets.lerobot.layout import (
    CODEBASE_VERSION, DEFAULT_FEATURES, INFO_PATH, TASKS_PATH, UnsupportedVersionError, format_path, inside,
)
from dq_datasets.lerobot import v21
from dq_datasets.lerobot.video import episode_columns
from dq_datasets.hdf5.layout import MAX_JSON_BYTES, guard_h5
from dq_datasets.schema import MalformedDatasetError
from dq_datasets.schema import DatasetFileNotFoundError
from dq_datasets.tasks import MAX_CONTROL_FREQ, MIN_CONTROL_FREQ, is_control_freq

__all__ = ["LeRobotSource", "read_parquet", "EpisodeSpan"]

_EPISODE_COLUMNS = ("episode_index", "length", "data/chunk_index", "data/file_index", "dataset_from_index", "dataset_to_index")


def parquet_error(exc: Exception, root: Path, rel: str) -> MalformedDatasetError:
    """The typed error for a parquet file pyarrow cannot read (with the hint for one never finished)."""
    hint = ""
    if isinstance(exc, pa.ArrowInvalid) and ("footer" in str(exc).lower() or "magic" in str(exc).lower()):
        hint = " (no parquet footer: the writer was not closed; LeRobot needs finalize() after recording)"
    return MalformedDatasetError(str(root), f"unreadable parquet: {exc}{hint}", field=rel)


def read_parquet(path: Path, root: Path, columns: list[str] | None = None) -> pa.Table:
    """``pq.read_table`` with LeRobot-specific failures turned into :class:`MalformedDatasetError`."""
    rel = str(path.relative_to(root)) if path.is_relative_to(root) else str(path)
    inside(root, path, rel)
    if not path.is_file():
        raise MalformedDatasetError(str(root), "missing file", field=rel)
    try:
        return pq.read_table(path, columns=columns)
    except (OSError, pa.ArrowException, KeyError) as exc:
        raise parquet_error(exc, root, rel) from exc


@dataclass(frozen=True)
class EpisodeSpan:
    """One row of the episode table: global frame range ``[start, stop)``, its data file and, per
    video feature, ``(chunk, file, from_timestamp)`` of its frames."""

    index: int
    length: int
    start: int
    stop: int
    chunk: int
    file: int
    tasks: tuple[str, ...]
    videos: dict[str, tuple[int, int, float]] = field(default_factory=dict)


class LeRobotSource:
    """A checked, read-only view of a LeRobot v3.0 dataset folder (nothing is loaded eagerly but meta)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetFileNotFoundError(f"{self.root}: no such dataset folder")
        with guard_h5(self.root, extra=(pa.ArrowException,)):
            self._open()

    def _open(self) -> None:
        self.notes: list[str] = []  # what is off but does not stop the folder being read
        self.lacking: list[str] = []  # LeRobot default features info.json lacks (a v2.1 folder may)
        self.info = self._info()
        self.fps = self.info["fps"]
        self.features: dict[str, dict[str, Any]] = {**self.info["features"],
                                                    **{k: dict(DEFAULT_FEATURES[k]) for k in self.lacking}}
        if self.video_keys and not isinstance(self.info.get("video_path"), str):
            raise self._err(f"video features {self.video_keys} but no video_path template", f"{INFO_PATH}:video_path")
        self.tasks = self._tasks()
        self.episodes = self._episodes()
        self._files: dict[tuple[int, int], Path] = {}
        for ep in self.episodes:
            key = (ep.chunk, ep.file)
            if key not in self._files:
                path = format_path(self.root, self.info["data_path"], "data_path", **v21.template_values(self.version, chunk=ep.chunk,
                                                                                                           file=ep.file))
                if not path.is_file():
                    raise MalformedDatasetError(str(self.root), f"data file of episode {ep.index} is missing", field=str(path.relative_to(self.root)))
                self._files[key] = path
        if self.lacking and self._files:
            first = next(iter(self._files.values()))
            try:
                columns = pq.read_schema(first).names
            except (OSError, pa.ArrowException):
                columns = read_parquet(first, self.root).column_names  # raises, with the footer hint
            self.notes.append(v21.lacking_note(self.lacking, columns))
        if self.info.get("video_path") is not None:
            format_path(self.root, self.info["video_path"], "video_path", video_key="k", **v21.template_values(self.version, chunk=0, file=0))
        # feature -> episodes whose video file is absent (a common download: data/ and meta/ only)
        self.missing_videos: dict[str, list[int]] = {}
        for ep in self.episodes:
            for key in ep.videos:
                if not self.video_file(ep, key).is_file():
                    self.missing_videos.setdefault(key, []).append(ep.index)

    def missing_video_note(self, key: str) -> str:
        """The finding for video feature ``key`` whose files are (partly) absent."""
        n = len(self.missing_videos[key])
        return f"{key}: skipped: video missing ({n} of {len(self.episodes)} episodes' files absent)"

    @property
    def video_keys(self) -> list[str]:
        """Features stored as video (their frames are in ``videos/``, not in the data files)."""
        return [n for n, f in self.features.items() if f.get("dtype") == "video"]

    def video_file(self, ep: EpisodeSpan, key: str) -> Path:
        """The MP4 file holding episode ``ep``'s frames of video feature ``key``."""
        chunk, file, _ = ep.videos[key]
        return format_path(self.root, self.info.get("video_path"), "video_path", video_key=key,
                           **v21.template_values(self.version, chunk=chunk, file=file))

    def _err(self, message: str, field: str | None = None) -> MalformedDatasetError:
        return MalformedDatasetError(str(self.root), message, field=field)

    def _info(self) -> dict[str, Any]:
        path = inside(self.root, self.root / INFO_PATH, INFO_PATH)
        if not path.is_file():
            raise self._err("missing: not a LeRobot dataset folder (or an incomplete copy of one)", INFO_PATH)
        if path.stat().st_size > MAX_JSON_BYTES:
            raise self._err(f"{path.stat().st_size} bytes, over the {MAX_JSON_BYTES}-byte limit", INFO_PATH)
        try:
            info = json.loads(path.read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError, RecursionError) as exc:
            raise self._err(f"not valid JSON ({exc})", INFO_PATH) from exc
        if not isinstance(info, dict):
            raise self._err("must be a JSON object", INFO_PATH)
        version = info.get("codebase_version")
        if version != CODEBASE_VERSION and version not in v21.V21_VERSIONS:
            raise UnsupportedVersionError(str(self.root), f"codebase_version {version!r}: DQ reads LeRobot v3.0 and v2.0/v2.1",
                                          field=f"{INFO_PATH}:codebase_version")
        self.version: str = version
        problems = []
        fps = info.get("fps")
        if not is_control_freq(fps):  # the folder's control rate: metrics' time step (jerk divides by dt**3)
            problems.append(f"fps {fps!r} must be a number of frames per second in [{MIN_CONTROL_FREQ:g}, {MAX_CONTROL_FREQ:g}]")
        for key in ("total_episodes", "total_frames"):
            if isinstance(info.get(key), bool) or not isinstance(info.get(key), int) or info[key] < 0:
                problems.append(f"{key} {info.get(key)!r} must be a non-negative int")
        feats = info.get("features")
        if not isinstance(feats, dict):
            problems.append("features must be an object")
        else:
            for name, ft in feats.items():
                if not isinstance(ft, dict) or "dtype" not in ft or not isinstance(ft.get("shape"), list):
                    problems.append(f"feature {name!r} needs dtype and a shape list")
            missing = [k for k in DEFAULT_FEATURES if k not in feats]
            if missing and version in v21.V21_VERSIONS:
                self.lacking = missing  # read from the data files' columns or derived (v21.default_columns)
            elif missing:
                problems.append(f"features lack LeRobot's default {missing}")
        if "data_path" not in info:
            problems.append("data_path missing")
        if problems:
            raise MalformedDatasetError(str(self.root), "; ".join(problems), field=INFO_PATH, problems=problems)
        return info

    def _tasks(self) -> dict[int, str]:
        if self.version in v21.V21_VERSIONS:
            return v21.tasks(self.root)
        table = read_parquet(self.root / TASKS_PATH, self.root)
        names = [n for n in table.column_names if n != "task_index"]
        if "task_index" not in table.column_names or not names:
            raise self._err(f"needs a task_index column and the task text (columns: {table.column_names})", TASKS_PATH)
        text = "task" if "task" in names else names[0]
        return {int(i): str(t) for i, t in zip(table.column("task_index").to_pylist(), table.column(text).to_pylist())}

    def _episodes(self) -> list[EpisodeSpan]:
        rows = v21.episode_rows(self.root, self.info, self.video_keys) if self.version in v21.V21_VERSIONS else self._episode_table()
        rows.sort(key=lambda r: r["episode_index"])
        return self._check_spans(rows)

    def _episode_table(self) -> list[dict[str, Any]]:
        """The rows of a v3.0 folder's episode table (``meta/episodes/chunk-*/file-*.parquet``)."""
        files = sorted((self.root / "meta" / "episodes").glob("*/*.parquet"))
        if not files:
            raise self._err("no episode files (meta/episodes/chunk-*/file-*.parquet)", "meta/episodes")
        rows: list[dict[str, Any]] = []
        for f in files:
            try:
                schema_names = pq.read_schema(f).names
            except (OSError, pa.ArrowException):
                read_parquet(f, self.root)  # raises, with the footer hint
                raise
            missing = [c for c in _EPISODE_COLUMNS if c not in schema_names]
            if missing:
                raise self._err(f"episode table lacks columns {missing}", str(f.relative_to(self.root)))
            vids = [c for k in self.video_keys for c in episode_columns(k)[:3]]
            missing = [c for c in vids if c not in schema_names]
            if missing:
                raise self._err(f"episode table lacks the video columns {missing}", str(f.relative_to(self.root)))
            cols = list(_EPISODE_COLUMNS) + (["tasks"] if "tasks" in schema_names else []) + vids
            rows += read_parquet(f, self.root, cols).to_pylist()
        return rows

    def _check_spans(self, rows: list[dict[str, Any]]) -> list[EpisodeSpan]:
        spans, problems, prev = [], [], 0
        for i, r in enumerate(rows):
            ep = EpisodeSpan(int(r["episode_index"]), int(r["length"]), int(r["dataset_from_index"]), int(r["dataset_to_index"]),
                             int(r["data/chunk_index"]), int(r["data/file_index"]), tuple(r.get("tasks") or ()),
                             {k: (int(r[c[0]]), int(r[c[1]]), float(r[c[2]])) for k in self.video_keys for c in [episode_columns(k)]})
            if ep.index != i:
                problems.append(f"episode indices must be 0..{len(rows) - 1}, found {ep.index} at position {i}")
            if ep.start != prev:
                problems.append(f"episode {ep.index}: dataset_from_index {ep.start} != {prev} (end of the previous episode)")
            if ep.stop - ep.start != ep.length or ep.length <= 0:
                problems.append(f"episode {ep.index}: [{ep.start}, {ep.stop}) does not hold length {ep.length} frames")
            prev = ep.stop
            spans.append(ep)
            if len(problems) >= 10:
                break
        if not problems:  # the totals are a summary: with a consistent episode table, a stale one is only noted
            if len(rows) != self.info["total_episodes"]:
                self.notes.append(f"{len(rows)} episodes in meta/episodes, info.json says total_episodes "
                                  f"{self.info['total_episodes']}: read as meta/episodes says")
            if prev != self.info["total_frames"]:
                self.notes.append(f"episodes end at frame {prev}, info.json says total_frames {self.info['total_frames']}: "
                                  "read as meta/episodes says")
        if problems:
            raise MalformedDatasetError(str(self.root), "inconsistent index ranges: " + "; ".join(problems), field="meta/episodes", problems=problems)
        return spans

    def data_files(self) -> list[tuple[tuple[int, int], Path, list[EpisodeSpan]]]:
        """``((chunk, file), path, episodes)`` per data file, in file order."""
        out: dict[tuple[int, int], list[EpisodeSpan]] = {}
        for ep in self.episodes:
            out.setdefault((ep.chunk, ep.file), []).append(ep)
        return [(k, self._files[k], eps) for k, eps in sorted(out.items())]

    def _with_defaults(self, table: pa.Table, rel: str, episodes: list[EpisodeSpan]) -> pa.Table:
        """A v2.1 data file's rows with the default columns it lacks derived (:func:`v21.default_columns`)."""
        if len(episodes) != 1 or table.num_rows != episodes[0].length:
            raise self._err(f"{table.num_rows} rows, episode(s) {[e.index for e in episodes]} have "
                            f"{sum(e.length for e in episodes)}: the default columns info.json lacks cannot be derived", rel)
        ep = episodes[0]
        return v21.default_columns(table, self.lacking, episode=ep.index, start=ep.start, length=ep.length, fps=float(self.fps),
                                   task_index=self._task_index(ep, rel))

    def _task_index(self, ep: EpisodeSpan, rel: str) -> int:
        """The task index of ``ep``'s first task (``meta/episodes.jsonl``), or the folder's only task."""
        by_text = {t: i for i, t in self.tasks.items()}
        if ep.tasks and ep.tasks[0] in by_text:
            return by_text[ep.tasks[0]]
        if len(self.tasks) == 1:
            return next(iter(self.tasks))
        raise self._err(f"episode {ep.index}: no task_index column and its tasks {list(ep.tasks)} are not in "
                        f"{v21.TASKS_JSONL}", rel)

    def episode_frames(self, table: pa.Table, path: Path, episodes: list[EpisodeSpan]) -> dict[int, pa.Table]:
        """Split one data file's table into episodes, checking rows against the episode table."""
        rel = str(path.relative_to(self.root))
        if self.lacking:
            table = self._with_defaults(table, rel, episodes)
        for col in ("episode_index", "index", "frame_index"):
            if col not in table.column_names:
                raise self._err(f"data file lacks column {col!r}", rel)
        ep_col = table.column("episode_index").to_numpy()
        idx_col = table.column("index").to_numpy()
        out = {}
        for ep in episodes:
            rows = np.flatnonzero(ep_col == ep.index)
            if len(rows) != ep.length or (len(rows) and rows[-1] - rows[0] + 1 != len(rows)):
                raise self._err(f"episode {ep.index}: {len(rows)} (contiguous: {len(rows) and rows[-1] - rows[0] + 1 == len(rows)}) rows, the episode table says {ep.length}", rel)
            part = table.slice(int(rows[0]), ep.length)
            if not np.array_equal(idx_col[rows], np.arange(ep.start, ep.stop)):
                raise self._err(f"episode {ep.index}: index column is not {ep.start}..{ep.stop - 1}", rel)
            if not np.array_equal(part.column("frame_index").to_numpy(), np.arange(ep.length)):
                raise self._err(f"episode {ep.index}: frame_index is not 0..{ep.length - 1}", rel)
            out[ep.index] = part
        return out

