"""Export a robomimic HDF5 file (or a selection of its demos) as a LeRobot v3.0 dataset.

Written directly with pyarrow (no LeRobot needed, no per-frame loop): each demo is read once
(:class:`~dq_datasets.hdf5.bulk.DemoReads`: low-level, contiguous datasets by file offset), turned into whole-episode columns, and
buffered into row groups of the current ``data/chunk-XXX/file-YYY.parquet``; a new file starts
when the next episode would pass ``data_files_size_in_mb`` (uncompressed Arrow size, so files
on disk stay below it), a new chunk folder after ``chunks_size`` files. Per-episode stats come
from one padded sort over all episodes. Float features are float64 by default (exact; LeRobot's
reader returns float32 tensors either way). Camera frames become ``observation.images.<camera>``
features: by default video (each camera's episodes encoded in turn into
``videos/<key>/chunk-XXX/file-YYY.mp4``, :mod:`.video`), or PNG bytes in the data files with
``images_as="png"``; their stats are those of the source frames.

What LeRobot has no field for goes to the sidecar (:mod:`.sidecar`), so
:func:`~dq_datasets.lerobot.import_.import_lerobot` rebuilds the file exactly. The output
appears at ``out_dir`` only when complete (:func:`dq_datasets.atomic.atomic_path`).

Example (a real file round trip lives in the tests):

>>> import tempfile, os, numpy as np
>>> from dq_datasets.hdf5 import RobomimicWriter
>>> from dq_datasets.schema import EpisodeRecord
>>> ep = EpisodeRecord(obs={"robot0_eef_pos": np.zeros((4, 3))}, actions=np.zeros((4, 7)),
...                    rewards=np.zeros(4), dones=np.array([0, 0, 0, 1]))
>>> with tempfile.TemporaryDirectory() as d:
...     with RobomimicWriter(os.path.join(d, "a.hdf5"), {"env_name": "Lift", "env_kwargs": {"control_freq": 20}}) as w:
...         _ = w.add_episode(ep)
...     r = export_lerobot(os.path.join(d, "a.hdf5"), os.path.join(d, "out"), state_keys=["robot0_eef_pos"])
...     r.episodes, r.frames, sorted(os.listdir(os.path.join(d, "out", "meta")))
(1, 4, ['dq', 'episodes', 'info.json', 'stats.json', 'tasks.parquet'])
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dq_datasets.hdf5 import RobomimicReader
from dq_datasets.hdf5.bulk import DemoReads
from dq_datasets.hdf5.layout import decode_attrs, guard_h5, int_attr, text_value
from dq_datasets.lerobot import sidecar as sc
from dq_datasets.atomic import atomic_path
from dq_datasets.lerobot.episode import EpisodeArrays, frame_columns, read_episode, sidecar_steps
from dq_datasets.lerobot.layout import CODEBASE_VERSION, DATA_PATH, INFO_PATH, STATS_PATH, VIDEO_PATH, column
from dq_datasets.lerobot.plan import DEFAULT_STATE_KEYS, ExportOptions, Plan, make_plan
from dq_datasets.lerobot.stats import (
    aggregate_stats, episodes_stats_matrix, image_stats, merged_stats_matrix, split_stats, stack_columns, stats_to_json,
)
from dq_datasets.lerobot.video import VideoFiles, episode_columns, video_info
from dq_datasets.lerobot.write import DataFiles, list_column, png_column, write_episodes, write_tasks
from dq_datasets.schema import DemoNotFoundError, InvalidArgument, MalformedDatasetError

__all__ = ["export_lerobot", "ExportOptions", "ExportResult", "DEFAULT_STATE_KEYS"]

_EPISODE_FIELDS = [
    ("episode_index", pa.int64()), ("tasks", pa.list_(pa.string())), ("length", pa.int64()), ("data/chunk_index", pa.int64()),
    ("data/file_index", pa.int64()), ("dataset_from_index", pa.int64()), ("dataset_to_index", pa.int64()),
]


def _episode_schema(video_keys: Sequence[str]) -> pa.Schema:
    """The episode table's columns before the stats: LeRobot's, then each video key's four."""
    types = (pa.int64(), pa.int64(), pa.float64(), pa.float64())
    return pa.schema(_EPISODE_FIELDS + [(c, t) for k in video_keys for c, t in zip(episode_columns(k), types)])


# Demo attributes the export does not carry (the importer's writer recreates them).
_UNUSED_ATTRS = frozenset({"num_samples", "dq_complete"})


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_lerobot` wrote."""

    path: Path
    episodes: int
    frames: int
    data_files: int
    features: list[str]
    sidecar_columns: list[str]
    notes: list[str]
    seconds: float

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("inf")


_STATS_BATCH = 64  # episodes per stats batch (bounds the stacked copy; stats come out the same)


def _batch_stats(batch: list[list[np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Per-episode stats of a batch of episodes: ``(E, 9, D)`` and the stacked ``(D, n)`` rows (segments sorted)."""
    lengths = np.array([cols[0].shape[0] for cols in batch])
    x = stack_columns([np.concatenate(parts) for parts in zip(*batch)])
    return episodes_stats_matrix(x, lengths), x


def _same_bytes(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit-equal (``-0.0 != 0.0``, NaN payloads count), without copying contiguous arrays."""
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.flags.c_contiguous and b.flags.c_contiguous and a.size:
        return bool(np.array_equal(a.reshape(-1).view(np.uint8), b.reshape(-1).view(np.uint8)))
    return a.tobytes() == b.tobytes()


class _Exporter:
    """One export run: reads each demo once (:class:`DemoReads`), buffers its columns, collects stats and sidecar entries."""

    def __init__(self, reader: RobomimicReader, reads: DemoReads, plan: Plan, root: Path, limit_mb: float, chunks_size: int,
                 video_mb: float):
        self.r, self.p, self.root = reader, plan, root
        self._reads = reads
        self.files = DataFiles(root, plan.features, list(plan.steps), limit_mb, chunks_size)
        self.image_of = {f: k for k, f in plan.image_keys.items()}
        self.video_mb = video_mb
        self.videos = {name: VideoFiles(root, name, plan.fps, video_mb, chunks_size)
                       for name in self.image_of if plan.images_as == "video"}
        self.frames = 0
        self.rows: list[dict[str, Any]] = []
        self.ep_images: list[dict[str, dict[str, np.ndarray]]] = []
        self.spec: dict[str, tuple[int, np.dtype]] = {}
        self.numeric = [n for n in plan.features if n not in self.image_of]
        self._batch: list[list[np.ndarray]] = []  # numeric columns of episodes not yet in a stats batch
        self._stats: list[tuple[np.ndarray, np.ndarray]] = []
        self.model_files: dict[str, int] = {}
        self.episodes: list[dict[str, Any]] = []
        self.last_next: dict[str, list[np.ndarray]] = {}

    def read(self, ep: int, demo: str) -> tuple[int, int, EpisodeArrays, dict[str, Any]]:
        """Everything of ``demo`` from the HDF5 file: its arrays and its sidecar entry."""
        arrays = read_episode(self._reads, self.p, demo)
        n = arrays.n
        attrs = self._reads.attrs(demo, _UNUSED_ATTRS)
        seed, mf = attrs.get("seed"), attrs.get("model_file")
        if seed is not None:
            seed = int_attr(seed, str(self.r.path), demo, "@seed")
            if not -(2**63) <= seed < 2**63:
                raise MalformedDatasetError(str(self.r.path), f"{seed} does not fit int64 (import would reject it)", demo, "@seed")
        entry: dict[str, Any] = {"demo": demo, "length": n, "seed": seed,
                                 "metadata": decode_attrs(attrs, str(self.r.path), demo)}  # type: ignore[arg-type]
        if mf is not None:
            mf = text_value(mf, str(self.r.path), demo, "@model_file")
        entry["model_file"] = None if mf is None else self.model_files.setdefault(str(mf), len(self.model_files))
        start = self.frames
        self.frames += n
        return ep, start, arrays, entry

    def process(self, ep: int, start: int, arrays: EpisodeArrays, entry: dict[str, Any]) -> None:
        """Columns, stats and sidecar rows of one episode read by :meth:`read` (episodes in order)."""
        p, n, obs = self.p, arrays.n, arrays.obs
        cols: dict[str, Any] = dict(frame_columns(p, arrays, ep, start))
        if not self.spec:
            self.spec = {name: (int(np.prod(cols[name].shape[1:], dtype=int)), cols[name].dtype) for name in self.numeric}
        nbytes = sum(v.nbytes for v in cols.values())
        images = {}
        row: dict[str, Any] = {}
        for name, key in self.image_of.items():
            images[name] = image_stats(obs[key])  # of the source frames, as LeRobot's writer computes them
            if name in self.videos:
                row.update(self.videos[name].add(obs[key]))
                continue
            cols[name] = png_column(obs[key])
            nbytes += cols[name].nbytes
        self.ep_images.append(images)
        self._batch.append([cols[name] for name in self.numeric])
        if len(self._batch) >= _STATS_BATCH:
            self._submit_stats()
        steps = self._steps(ep, arrays, entry)
        chunk, file = self.files.add(cols, steps, nbytes + (sum(getattr(v, "nbytes", 8) for v in steps.values()) if steps else 0))
        self.episodes.append(entry)
        self.rows.append({"episode_index": ep, "tasks": [p.task], "length": n, "data/chunk_index": chunk, "data/file_index": file,
                          "dataset_from_index": start, "dataset_to_index": start + n, **row})

    def _submit_stats(self) -> None:
        if self._batch:
            batch, self._batch = self._batch, []
            self._stats.append(_batch_stats(batch))

    def run(self, demos: Sequence[str]) -> None:
        """Export ``demos`` in order. (Threads measured slower: the reads hold the GIL in short HDF5 calls.)"""
        for ep, demo in enumerate(demos):
            self.process(*self.read(ep, demo))

    def _steps(self, ep: int, arrays: EpisodeArrays, entry: dict[str, Any]) -> dict[str, Any] | None:
        """The sidecar's per-step row of episode ``ep`` (``None`` without sidecar steps); keeps
        ``next_obs`` (its last row, or all of it when it is not ``obs`` shifted by one)."""
        obs, nxt = arrays.obs, arrays.next_obs
        entry["next_obs"] = None
        if nxt:
            shifted = all(_same_bytes(nxt[k][:-1], obs[k][1:]) for k in nxt)
            entry["next_obs"] = "shift" if shifted else "full"
            for k, v in nxt.items():
                self.last_next.setdefault(k, []).append(v[-1])
            if not shifted:  # rare: next_obs is not obs shifted by one; keep it whole
                path = self.root / sc.SIDECAR_DIR / "next_obs" / f"episode-{ep:06d}.parquet"
                path.parent.mkdir(parents=True, exist_ok=True)
                pq.write_table(pa.table({k: column(v, list(v.shape[1:]) or [1]) for k, v in nxt.items()}), path)
        if not self.p.steps:
            return None
        steps, entry["absent"] = sidecar_steps(self.p, arrays, str(self.r.path))
        return {"episode_index": ep, **steps}

    def finish(self, masks: dict[str, list[int]], env_args: str | None, data_attrs: dict[str, Any]) -> None:
        self._submit_stats()
        self.files.close()
        for v in self.videos.values():
            v.close()
        p, root = self.p, self.root
        table = pa.Table.from_pylist(self.rows, schema=_episode_schema(list(self.videos)))
        lengths = np.array([row["length"] for row in self.rows])
        results = self._stats
        x = np.concatenate([xb for _, xb in results], axis=1)  # (D, frames), each episode's segment sorted
        ep_matrix = np.concatenate([m for m, _ in results])
        per_episode = split_stats(ep_matrix, lengths, self.spec)
        for name in self.image_of:
            per_episode[name] = {k: np.stack([e[name][k] for e in self.ep_images]) for k in self.ep_images[0][name]}
        for name in p.features:
            for key, values in per_episode[name].items():
                table = table.append_column(f"stats/{name}/{key}", list_column(values))
        write_episodes(root, table, self.files.limit / 1024 / 1024, self.files.chunks_size)
        write_tasks(root, [p.task])
        total = merged_stats_matrix(x, ep_matrix, lengths)
        dataset_stats = split_stats(total, np.array([self.frames]), self.spec)
        dataset_stats.update({name: aggregate_stats([e[name] for e in self.ep_images]) for name in self.image_of})
        (root / STATS_PATH).write_text(json.dumps(stats_to_json({name: dataset_stats[name] for name in p.features}), indent=4))
        size_mb = self.files.limit / 1024 / 1024
        features = {name: dict(ft) for name, ft in p.features.items()}
        for name, v in self.videos.items():
            if v.first_path is not None:
                features[name]["info"] = video_info(v.first_path)
        info = {
            "codebase_version": CODEBASE_VERSION, "robot_type": p.robot_type, "total_episodes": len(self.rows),
            "total_frames": self.frames, "total_tasks": 1, "chunks_size": self.files.chunks_size,
            "data_files_size_in_mb": int(size_mb) if float(size_mb).is_integer() else size_mb,
            "video_files_size_in_mb": int(self.video_mb) if float(self.video_mb).is_integer() else self.video_mb,
            "fps": p.fps, "splits": {"train": f"0:{len(self.rows)}"},
            "data_path": DATA_PATH, "video_path": VIDEO_PATH if self.videos else None, "features": features,
        }
        (root / INFO_PATH).write_text(json.dumps(info, indent=4))
        self._write_sidecar(masks, env_args, data_attrs)

    def _write_sidecar(self, masks: dict[str, list[int]], env_args: str | None, data_attrs: dict[str, Any]) -> None:
        p, root = self.p, self.root
        if self.model_files:
            sc.write_strings(root / sc.MODEL_FILES_PATH, "model_file", list(self.model_files))
        last: dict[str, dict[str, Any]] = {}
        if self.last_next:
            cols = {"episode_index": pa.array([i for i, e in enumerate(self.episodes) if e["next_obs"]], pa.int64())}
            for k, rows in self.last_next.items():
                arr = np.stack(rows)
                cols[k] = column(arr, list(arr.shape[1:]) or [1])
                last[k] = {"shape": list(arr.shape[1:]), "dtype": arr.dtype.str}
            pq.write_table(pa.table(cols), root / sc.LAST_NEXT_OBS_PATH, compression="zstd")
        sc.write_sidecar(root, sc.Sidecar(env_args=env_args, data_attrs=data_attrs, masks=masks, episodes=self.episodes,
                                          layout=p.layout_json(), steps={k: v.to_json() for k, v in p.steps.items()},
                                          last_next_obs=last, source=str(self.r.path)))


def _select(reader: RobomimicReader, demos: Sequence[str] | None, mask: str | None) -> list[str]:
    if demos is None:
        selected = reader.demos()
    else:
        selected = [str(d) for d in demos]
        missing = [d for d in selected if d not in reader]
        if missing:
            raise DemoNotFoundError(f"{reader.path}: demos not in the file: {missing[:10]}")
        if len(set(selected)) != len(selected):
            raise InvalidArgument(f"demos listed more than once: {sorted({d for d in selected if selected.count(d) > 1})[:10]}")
    if mask is not None:
        keep = set(reader.mask(mask))
        selected = [d for d in selected if d in keep]
    return selected


def _raw_data_attrs(reads: DemoReads) -> tuple[str | None, dict[str, Any]]:
    attrs = reads.data_attrs()
    env = attrs.get("env_args")
    env_raw = env.decode("utf-8") if isinstance(env, bytes) else (None if env is None else str(env))
    return env_raw, {k: sc.encode_attr(v) for k, v in attrs.items() if k not in ("total", "env_args")}


def export_lerobot(
    source_path: str | Path,
    out_dir: str | Path,
    demos: Sequence[str] | None = None,
    options: ExportOptions | None = None,
    **overrides: Any,
) -> ExportResult:
    """Write demos of ``source_path`` as a LeRobot v3.0 dataset at ``out_dir``; return what was written.

    ``demos`` (a view's selection, in its order) defaults to every demo. ``options`` (an
    :class:`ExportOptions`) says how; keyword ``overrides`` replace single fields of it
    (``export_lerobot(src, out, mask="better", precision="float32")``, as before the options
    existed). Every field LeRobot has no place for travels in the sidecar. Raises
    :class:`~dq_datasets.schema.OutputExistsError` (a ``FileExistsError``) if ``out_dir`` exists
    (unless ``overwrite``) and the dataset layer's typed errors for bad input; nothing is left at
    ``out_dir`` on failure.
    """
    t0 = time.perf_counter()
    unknown = sorted(set(overrides) - set(ExportOptions.__dataclass_fields__))
    if unknown:
        raise InvalidArgument(f"export_lerobot: unknown options {unknown}; see ExportOptions")
    if "state_keys" in overrides:
        overrides["state_keys"] = tuple(overrides["state_keys"])
    opts = replace(options or ExportOptions(), **overrides)
    if opts.chunks_size < 1 or opts.data_files_size_in_mb <= 0 or opts.video_files_size_in_mb <= 0:
        raise InvalidArgument(f"chunks_size ({opts.chunks_size}), data_files_size_in_mb ({opts.data_files_size_in_mb}) and "
                              f"video_files_size_in_mb ({opts.video_files_size_in_mb}) must be positive")
    with guard_h5(source_path):
        return _export(source_path, Path(out_dir), demos, opts, t0)


def _export(source_path: str | Path, out: Path, demos: Sequence[str] | None, opts: ExportOptions, t0: float) -> ExportResult:
    with RobomimicReader(source_path) as reader:
        selected = _select(reader, demos, opts.mask)
        with DemoReads(reader, selected, max_unwritten_bytes=opts.max_unwritten_bytes) as reads:  # probes attributes and checks every demo before any read
            plan = make_plan(reader, reads, selected, opts)
            position = {d: i for i, d in enumerate(selected)}
            masks = {k: [position[d] for d in reader.mask(k) if d in position] for k in reader.filter_keys()}
            env_raw, data_attrs = _raw_data_attrs(reads)
            with atomic_path(out, is_dir=True, overwrite=opts.overwrite) as tmp:
                (tmp / "meta").mkdir()
                job = _Exporter(reader, reads, plan, tmp, opts.data_files_size_in_mb, opts.chunks_size, opts.video_files_size_in_mb)
                try:
                    job.run(selected)
                    job.finish(masks, env_raw, data_attrs)
                except BaseException:
                    job.files.abort()
                    for v in job.videos.values():
                        v.abort()
                    raise
    return ExportResult(out, len(selected), job.frames, job.files.count, list(plan.features), list(plan.steps),
                        list(plan.notes), time.perf_counter() - t0)
