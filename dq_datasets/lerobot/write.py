"""Low-level LeRobot v3.0 writers (pyarrow): buffered data files, episode tables, tasks, PNG columns.

:class:`DataFiles` buffers whole episodes and writes ``data/chunk-XXX/file-YYY.parquet`` (and
DQ's ``meta/dq/steps/`` twin, one row per episode) one file at a time: a new file starts when the next episode would
pass the size limit (uncompressed Arrow bytes, so files on disk stay below it), a new chunk
folder after ``chunks_size`` files, as LeRobot's writer does.
"""

from __future__ import annotations

import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dq_datasets.lerobot import sidecar as sc
from dq_datasets.lerobot.layout import DATA_PATH, EPISODES_PATH, IMAGE_TYPE, TASKS_PATH, column, feature_arrow_type

__all__ = ["DataFiles", "png_column", "list_column", "write_episodes", "write_tasks", "hf_metadata"]

ROW_GROUP_ROWS = 65536
_INT_COLUMNS = ["frame_index", "episode_index", "index", "task_index"]


def hf_metadata(features: dict[str, dict[str, Any]]) -> bytes:
    """The ``huggingface`` schema metadata ``datasets`` writes (lets it decode images without LeRobot)."""
    out: dict[str, Any] = {}
    for name, ft in features.items():
        if ft["dtype"] == "video":
            continue  # no data column: the frames are in videos/
        if ft["dtype"] == "image":
            out[name] = {"_type": "Image"}
        elif ft["shape"] == [1]:
            out[name] = {"dtype": ft["dtype"], "_type": "Value"}
        else:
            out[name] = {"feature": {"dtype": ft["dtype"], "_type": "Value"}, "length": ft["shape"][0], "_type": "List"}
    return json.dumps({"info": {"features": out}}).encode()


def png_column(frames: np.ndarray) -> pa.Array:
    """uint8 ``(n, H, W, 3)`` frames as LeRobot's image column: ``struct<bytes, path>`` of PNGs (lossless)."""
    from PIL import Image

    blobs = []
    for img in frames:
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="PNG", compress_level=1)
        blobs.append(buf.getvalue())
    paths = [f"frame-{i:06d}.png" for i in range(len(blobs))]
    return pa.StructArray.from_arrays([pa.array(blobs, pa.binary()), pa.array(paths, pa.string())], fields=list(IMAGE_TYPE))


def list_column(stacked: np.ndarray) -> pa.Array:
    """``(E, ...)`` -> ``list<...list<T>>`` rows, as LeRobot's episode table stores stats.

    >>> list_column(np.zeros((2, 3))).type
    ListType(list<item: double>)
    """
    arr: pa.Array = pa.array(np.ascontiguousarray(stacked).reshape(-1))
    for size in reversed(stacked.shape[1:]):
        arr = pa.ListArray.from_arrays(pa.array(np.arange(0, len(arr) + 1, size, dtype=np.int32)), arr)
    return arr


def _blobs(arrays: list[np.ndarray]) -> pa.Array:
    """A ``large_binary`` column: row ``i`` holds the raw C-order bytes of ``arrays[i]`` (one copy).

    >>> _blobs([np.arange(2, dtype=np.int8), np.arange(3, dtype=np.int8)]).to_pylist()
    [b'\\x00\\x01', b'\\x00\\x01\\x02']
    """
    flat = [np.ascontiguousarray(a).reshape(-1).view(np.uint8) for a in arrays]
    offsets = np.zeros(len(flat) + 1, dtype=np.int64)
    np.cumsum([f.size for f in flat], out=offsets[1:])
    data = np.concatenate(flat) if flat else np.zeros(0, np.uint8)
    return pa.LargeBinaryArray.from_buffers(pa.large_binary(), len(flat), [None, pa.py_buffer(offsets), pa.py_buffer(data)])


def _pandas_index_metadata() -> bytes:
    """pandas metadata making ``__index_level_0__`` the index of ``tasks.parquet`` (as LeRobot writes it)."""
    return json.dumps({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "attributes": {}, "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.3.0",
    }).encode()


def write_tasks(root: Path, tasks: list[str]) -> None:
    """``meta/tasks.parquet``: task text as the (pandas) index, ``task_index`` in first-seen order."""
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "__index_level_0__": pa.array(tasks, pa.large_string())})
    pq.write_table(table.replace_schema_metadata({b"pandas": _pandas_index_metadata()}), root / TASKS_PATH)


def _next(chunk: int, file: int, chunks_size: int) -> tuple[int, int]:
    return (chunk + 1, 0) if file == chunks_size - 1 else (chunk, file + 1)


def write_episodes(root: Path, table: pa.Table, limit_mb: float, chunks_size: int) -> None:
    """Write the episode table, split into files by ``limit_mb``, with the ``meta/episodes/*`` columns last."""
    per_row = table.nbytes / max(table.num_rows, 1)
    limit = limit_mb * 1024 * 1024
    chunk = file = start = 0
    size = 0.0
    bounds = []
    for i in range(table.num_rows):
        if i > start and size + per_row > limit:
            bounds.append((start, i, chunk, file))
            chunk, file = _next(chunk, file, chunks_size)
            start, size = i, 0.0
        size += per_row
    bounds.append((start, table.num_rows, chunk, file))
    for lo, hi, c, f in bounds:
        part = table.slice(lo, hi - lo)
        part = part.append_column("meta/episodes/chunk_index", pa.array([c] * (hi - lo), pa.int64()))
        part = part.append_column("meta/episodes/file_index", pa.array([f] * (hi - lo), pa.int64()))
        path = root / EPISODES_PATH.format(chunk_index=c, file_index=f)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(part, path, compression="snappy")


class DataFiles:
    """Writer of ``data/`` files and their ``meta/dq/steps/`` twins (same episodes, same numbers).

    Episodes are buffered into row groups of about ``ROW_GROUP_ROWS`` frames. (Encoding them in a
    background thread measured slower here: the reads hold the GIL in many short h5py calls.)
    """

    def __init__(self, root: Path, features: dict[str, dict[str, Any]], steps: Sequence[str], limit_mb: float, chunks_size: int):
        self.root, self.features, self.chunks_size = root, features, chunks_size
        self.limit = limit_mb * 1024 * 1024
        self.schema = pa.schema([(n, feature_arrow_type(f)) for n, f in features.items() if f["dtype"] != "video"],
                                metadata={b"huggingface": hf_metadata(features)})
        # The sidecar's per-step arrays: one row per episode, each array as its raw bytes (dtype and
        # shape in sidecar.json). Parquet encodes a blob about 10x faster than a fixed-size list.
        self.steps_schema = pa.schema([("episode_index", pa.int64())] + [(c, pa.large_binary()) for c in steps])
        self.chunk, self.file, self.count = 0, 0, 0
        self._writers: list[pq.ParquetWriter] = []
        self._data: list[dict[str, Any]] = []
        self._steps: list[dict[str, np.ndarray]] = []
        self._rows = 0
        self._bytes = 0
        self._started = False  # current file has (or will have) rows

    def add(self, data: dict[str, Any], steps: dict[str, np.ndarray] | None, nbytes: int) -> tuple[int, int]:
        """Add one episode (column -> per-frame array, or a ready Arrow array); return its (chunk, file)."""
        if self._started and self._bytes + nbytes > self.limit:
            self._end_file()
            self.chunk, self.file = _next(self.chunk, self.file, self.chunks_size)
        self._started = True
        self._data.append(data)
        if steps is not None:
            self._steps.append(steps)
        self._bytes += nbytes
        self._rows += len(data["index"])
        if self._rows >= ROW_GROUP_ROWS:
            self._write()
        return self.chunk, self.file

    def _table(self, parts: list[dict[str, Any]], specs: dict[str, dict[str, Any]], schema: pa.Schema) -> pa.Table:
        """One row group: ``specs`` (the features) give data columns their shapes; sidecar steps are blobs."""
        if schema is self.steps_schema:
            blobs = [pa.array([p[name] for p in parts], pa.int64()) if name == "episode_index"
                     else _blobs([p[name] for p in parts]) for name in schema.names]
            return pa.Table.from_arrays(blobs, schema=schema)
        arrays = []
        for name in schema.names:
            values = [p[name] for p in parts]
            if isinstance(values[0], pa.Array):
                arrays.append(pa.concat_arrays(values))
            else:
                arrays.append(column(np.concatenate(values), specs[name]["shape"] or [1]))
        return pa.Table.from_arrays(arrays, schema=schema)

    def _write(self) -> None:
        """Write the buffered episodes as one row group of the current file."""
        data, steps, rows, chunk, file = self._data, self._steps, self._rows, self.chunk, self.file
        self._data, self._steps, self._rows = [], [], 0
        if not data:
            return
        pairs = [(DATA_PATH, data, self.features, self.schema)]
        if steps:
            pairs.append((sc.STEPS_PATH, steps, {}, self.steps_schema))
        if not self._writers:
            for template, _, _, schema in pairs:
                path = self.root / template.format(chunk_index=chunk, file_index=file)
                path.parent.mkdir(parents=True, exist_ok=True)
                if schema is self.steps_schema:  # raw array blobs: nothing to compress or to filter on
                    opts: dict[str, Any] = {"compression": "none", "use_dictionary": False, "write_statistics": ["episode_index"]}
                else:  # statistics where readers filter (LeRobot's episodes=[...] pushes down episode_index)
                    opts = {"compression": "snappy", "use_dictionary": [c for c in _INT_COLUMNS if c in schema.names],
                            "write_statistics": [c for c in (*_INT_COLUMNS, "timestamp") if c in schema.names]}
                self._writers.append(pq.ParquetWriter(path, schema, **opts))
            self.count += 1
        for writer, (_, parts, specs, schema) in zip(self._writers, pairs):
            writer.write_table(self._table(parts, specs, schema), row_group_size=max(rows, 1))

    def _end_file(self) -> None:
        try:
            self._write()
        finally:
            writers, self._writers = self._writers, []
            for w in writers:
                w.close()
            self._bytes, self._started = 0, False

    def close(self) -> None:
        """Write what is buffered and close the current file (safe to call twice)."""
        self._end_file()

    def abort(self) -> None:
        """Close the current file without writing what is buffered (the export failed)."""
        for w in self._writers:
            try:
                w.close()
            except Exception:  # the output is being discarded; keep the original error
                pass
        self._writers, self._data, self._steps, self._rows, self._bytes = [], [], [], 0, 0
