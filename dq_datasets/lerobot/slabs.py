"""Read a LeRobot data file a slab of whole episodes at a time, not whole.

LeRobot's writer keeps data files up to ``data_files_size_in_mb`` (100 MB by default) and writes
one parquet row group per episode; reading a whole file for one episode would hold the file's
every row. :func:`file_rows` reads a file's footer and its ``episode_index`` column once (where
each episode's rows start); :func:`read_slab` reads the row groups of the episodes from one
onward, up to ``max_bytes`` of uncompressed data (at least that one episode), and checks them as
a whole file's rows are checked (:meth:`~dq_datasets.lerobot.source.LeRobotSource.episode_frames`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dq_datasets.lerobot.source import EpisodeSpan, LeRobotSource, parquet_error
from dq_datasets.schema import MalformedDatasetError

__all__ = ["FileRows", "file_rows", "read_slab"]


@dataclass(frozen=True)
class FileRows:
    """Where things are in one data file: each row group's first row (and the row count last), the
    file's uncompressed bytes per row, and each episode's first row."""

    group_starts: np.ndarray
    bytes_per_row: float
    first_row: dict[int, int]


def _file(src: LeRobotSource, path: Path) -> tuple[pq.ParquetFile, str]:
    rel = str(path.relative_to(src.root))
    try:
        return pq.ParquetFile(path), rel
    except (OSError, pa.ArrowException) as exc:
        raise parquet_error(exc, src.root, rel) from exc


def file_rows(src: LeRobotSource, path: Path) -> FileRows | None:
    """The row map of data file ``path``; None where it has no ``episode_index`` column (a v2.1
    file of one episode whose column is derived: read it whole)."""
    pf, rel = _file(src, path)
    md = pf.metadata
    if "episode_index" not in pf.schema_arrow.names:
        return None
    rows = [md.row_group(i).num_rows for i in range(md.num_row_groups)]
    size = sum(md.row_group(i).total_byte_size for i in range(md.num_row_groups))
    try:
        ep = np.asarray(pf.read(columns=["episode_index"]).column(0).to_numpy())
    except (OSError, pa.ArrowException) as exc:
        raise parquet_error(exc, src.root, rel) from exc
    starts = np.flatnonzero(np.r_[True, ep[1:] != ep[:-1]]) if ep.size else np.zeros(0, dtype=np.int64)
    first: dict[int, int] = {}
    for i in starts.tolist():
        first.setdefault(int(ep[i]), int(i))  # an episode split in two: the check of its rows refuses it
    return FileRows(np.cumsum([0, *rows]), size / max(1, md.num_rows), first)


def read_slab(src: LeRobotSource, path: Path, episodes: list[EpisodeSpan], want: EpisodeSpan, rows: FileRows,
              max_bytes: float) -> tuple[dict[int, pa.Table], frozenset[str]]:
    """``{episode index: its rows}`` for ``want`` and the episodes after it in ``episodes`` (the
    file's, in row order) while their rows stay within ``max_bytes``; and the file's own columns
    (before any a v2.1 folder lacks are derived)."""
    rel = str(path.relative_to(src.root))
    at = next(i for i, e in enumerate(episodes) if e.index == want.index)
    chosen, total = [], 0.0
    for ep in episodes[at:]:
        if chosen and total + ep.length * rows.bytes_per_row > max_bytes:
            break
        if ep.index not in rows.first_row:
            if not chosen:
                raise MalformedDatasetError(str(src.root), f"episode {ep.index}: no rows in the data file", field=rel)
            break
        chosen.append(ep)
        total += ep.length * rows.bytes_per_row
    r0 = rows.first_row[chosen[0].index]
    r1 = max(r0, max(rows.first_row[e.index] + e.length for e in chosen))
    starts = rows.group_starts
    g0 = int(np.searchsorted(starts, r0, side="right")) - 1
    g1 = int(np.searchsorted(starts, max(r0, r1 - 1), side="right")) - 1
    g1 = min(max(g0, g1), len(starts) - 2)
    pf, _ = _file(src, path)
    try:
        table = pf.read_row_groups(list(range(g0, g1 + 1)))
    except (OSError, pa.ArrowException) as exc:
        raise parquet_error(exc, src.root, rel) from exc
    table = table.slice(r0 - int(starts[g0]), r1 - r0)
    return src.episode_frames(table, path, chosen), frozenset(table.column_names)
