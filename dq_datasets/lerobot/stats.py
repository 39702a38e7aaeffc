"""Feature statistics in LeRobot's shape: ``min``, ``max``, ``mean``, ``std``, ``count`` and the
``q01``/``q10``/``q50``/``q90``/``q99`` quantiles its quantile normalisation needs.

Shapes follow LeRobot 0.4.4: a vector feature of width ``d`` has ``(d,)`` stats, a shape-``[1]``
feature ``(1,)``, ``count`` is ``(1,)``; image stats are per channel over sampled frames, scaled
to ``[0, 1]``, shaped ``(3, 1, 1)``.

Differences from LeRobot, on purpose: quantiles here are exact (``np.quantile`` with
``method="inverted_cdf"``, the smallest value reaching the fraction ``q`` of frames) where LeRobot
estimates the same quantity from 5000-bin histograms (within about one bin width), and the dataset-level numeric stats are computed over all frames at once, where LeRobot
averages the per-episode quantiles weighted by count (not a quantile of the whole set).
Image dataset stats are aggregated from episode stats, as LeRobot does.

>>> s = numeric_stats(np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]))
>>> s["mean"].tolist(), s["count"].tolist(), s["q50"].tolist()
([2.0, 3.0], [3], [2.0, 3.0])
>>> numeric_stats(np.array([1, 2, 3]))["min"].tolist()
[1]
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from dq_datasets.lerobot.layout import QUANTILES, STAT_KEYS

__all__ = ["numeric_stats", "columns_stats", "stats_matrix", "stack_columns", "sorted_stats_matrix", "merged_stats_matrix", "episodes_stats_matrix", "split_stats", "image_stats", "aggregate_stats", "sample_indices", "stats_to_json"]

Stats = dict[str, np.ndarray]


def numeric_stats(values: np.ndarray) -> Stats:
    """Stats of per-frame ``values`` ``(n,)`` or ``(n, d)`` over the frame axis (``n >= 1``).

    ``min``/``max`` keep an integer or bool dtype (as LeRobot's do); the rest are float64.
    """
    return columns_stats({"x": values})["x"]


def _inverted_cdf_index(n: int, q: float) -> int:
    """Index into ``n`` sorted values of the ``q`` quantile, ``np.quantile(method="inverted_cdf")``'s rule.

    >>> [_inverted_cdf_index(250, q) for q in QUANTILES]
    [2, 24, 124, 224, 247]
    """
    percent = round(q * 100)
    return max(-(-n * percent // 100), 1) - 1


def stack_columns(columns: list[np.ndarray]) -> np.ndarray:
    """``(D, n)`` float64 rows of ``(n, ...)`` columns side by side (``D``: their total width)."""
    n = columns[0].shape[0]
    return np.concatenate([np.asarray(a).reshape(n, -1).T.astype(np.float64) for a in columns], axis=0)


def _pick(n: int, offset: int = 0) -> list[int]:
    return [offset, offset + n - 1] + [offset + _inverted_cdf_index(n, q) for q in QUANTILES]


def sorted_stats_matrix(x: np.ndarray) -> np.ndarray:
    """``(9, D)``: min, max, mean, std, q01..q99 of the rows of ``x`` ``(D, n)``, which it sorts in place."""
    mean, std = x.mean(axis=1), x.std(axis=1)
    x.sort(axis=1)
    picked = x[:, _pick(x.shape[1])]
    return np.stack([picked[:, 0], picked[:, 1], mean, std, *picked[:, 2:].T])


def merged_stats_matrix(x: np.ndarray, episodes: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``(9, D)`` stats of all frames from the episodes' ``(E, 9, D)`` stats plus ``x`` ``(D, N)`` for the quantiles.

    min/max/mean/std combine exactly (pooled variance); the quantiles partition ``x`` in place.
    """
    w = (np.asarray(lengths, dtype=np.float64) / float(np.sum(lengths)))[:, None]
    mean = (episodes[:, 2] * w).sum(axis=0)
    var = ((episodes[:, 3] ** 2 + (episodes[:, 2] - mean) ** 2) * w).sum(axis=0)
    kth = _pick(x.shape[1])[2:]
    x.partition(kth, axis=1)
    return np.stack([episodes[:, 0].min(axis=0), episodes[:, 1].max(axis=0), mean, np.sqrt(var), *x[:, kth].T])


def stats_matrix(columns: list[np.ndarray]) -> np.ndarray:
    """``(9, D)`` float64: min, max, mean, std, q01..q99 of ``(n, ...)`` columns side by side.

    ``D`` is the total width; :func:`split_stats` turns rows back into per-feature stats.
    """
    return sorted_stats_matrix(stack_columns(columns))


def episodes_stats_matrix(x: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """:func:`stats_matrix` of each episode: ``(E, 9, D)`` for ``x`` ``(D, N)`` = consecutive episodes.

    Sorts each episode's segment of ``x`` in place (one numpy call per episode, no copies).

    >>> x = np.array([[3.0, 1.0, 2.0, 20.0, 10.0]])
    >>> m = episodes_stats_matrix(x, np.array([3, 2]))
    >>> m[:, :3, 0].tolist(), x.tolist()
    ([[1.0, 3.0, 2.0], [10.0, 20.0, 15.0]], [[1.0, 2.0, 3.0, 10.0, 20.0]])
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    mean = np.add.reduceat(x, starts, axis=1) / lengths  # (D, E)
    sq = np.square(x - np.repeat(mean, lengths, axis=1))
    std = np.sqrt(np.add.reduceat(sq, starts, axis=1) / lengths)
    del sq
    for s, n in zip(starts.tolist(), lengths.tolist()):
        x[:, s : s + n].sort(axis=1)
    idx = np.array([_pick(n, s) for s, n in zip(starts.tolist(), lengths.tolist())])  # (E, 7)
    picked = x[:, idx]  # (D, E, 7)
    out = np.empty((len(lengths), 9, x.shape[0]))
    out[:, 0], out[:, 1] = picked[:, :, 0].T, picked[:, :, 1].T
    out[:, 2], out[:, 3] = mean.T, std.T
    out[:, 4:] = picked[:, :, 2:].transpose(1, 2, 0)
    return out


def split_stats(matrix: np.ndarray, counts: np.ndarray, columns: dict[str, tuple[int, np.dtype]]) -> dict[str, Stats]:
    """Per-feature stats from :func:`stats_matrix` rows ``(..., 9, D)`` (``columns``: name -> (width, dtype)).

    With a leading episode axis, each stat is ``(E, width)`` and ``count`` is ``(E, 1)``.
    """
    out: dict[str, Stats] = {}
    start = 0
    rows = dict(zip(("min", "max", "mean", "std", *STAT_KEYS[5:]), np.moveaxis(matrix, -2, 0)))
    for name, (width, dtype) in columns.items():
        sl = slice(start, start + width)
        start = sl.stop
        st: Stats = {k: v[..., sl] for k, v in rows.items()}
        if dtype.kind != "f":
            st["min"], st["max"] = st["min"].astype(dtype), st["max"].astype(dtype)
        st["count"] = np.asarray(counts, dtype=np.int64).reshape(*matrix.shape[:-2], 1)
        out[name] = {k: st[k] for k in STAT_KEYS}
    return out


def columns_stats(columns: dict[str, np.ndarray]) -> dict[str, Stats]:
    """:func:`numeric_stats` of several ``(n, ...)`` columns at once (one sort; faster)."""
    arrays = [np.asarray(v) for v in columns.values()]
    n = arrays[0].shape[0]
    spec = {name: (int(np.prod(a.shape[1:], dtype=int)), a.dtype) for name, a in zip(columns, arrays)}
    return split_stats(stats_matrix(arrays), np.array([n]), spec)


def sample_indices(n: int) -> np.ndarray:
    """Frames LeRobot samples for image stats: ``n**0.75`` of them, at least 100 (or ``n``), at most 10000.

    >>> len(sample_indices(50)), len(sample_indices(1000)), int(sample_indices(1000)[-1])
    (50, 177, 999)
    """
    lo = min(100, n)
    k = max(lo, min(int(n**0.75), 10_000))
    return np.round(np.linspace(0, n - 1, k)).astype(int)


def image_stats(frames: np.ndarray) -> Stats:
    """Per-channel stats of uint8 ``(n, H, W, C)`` frames (sampled as LeRobot does), in ``[0, 1]``, ``(C, 1, 1)``."""
    idx = sample_indices(int(frames.shape[0]))
    imgs = frames[idx]
    h, w = imgs.shape[1:3]
    if max(h, w) >= 300:  # LeRobot downsamples large frames to about 150 pixels before stats
        step = int(w / 150) if w > h else int(h / 150)
        imgs = imgs[:, ::step, ::step]
    chans = imgs.reshape(-1, imgs.shape[-1]).astype(np.float64) / 255.0
    out = numeric_stats(chans)
    out["count"] = np.array([len(idx)], dtype=np.int64)
    return {k: v if k == "count" else v.reshape(-1, 1, 1) for k, v in out.items()}


def aggregate_stats(parts: Sequence[Stats]) -> Stats:
    """Combine per-episode stats: exact min/max/mean/std; quantiles weighted by count (LeRobot's rule)."""
    counts = np.array([int(p["count"][0]) for p in parts], dtype=np.float64)
    total = counts.sum()
    shape = (-1,) + (1,) * (np.asarray(parts[0]["mean"]).ndim)
    w = (counts / total).reshape(shape)
    means = np.stack([p["mean"] for p in parts])
    mean = (means * w).sum(axis=0)
    var = ((np.stack([p["std"] for p in parts]) ** 2 + (means - mean) ** 2) * w).sum(axis=0)
    out: Stats = {
        "min": np.min(np.stack([p["min"] for p in parts]), axis=0),
        "max": np.max(np.stack([p["max"] for p in parts]), axis=0),
        "mean": mean,
        "std": np.sqrt(var),
        "count": np.array([int(total)], dtype=np.int64),
    }
    for key in STAT_KEYS[5:]:
        out[key] = (np.stack([p[key] for p in parts]) * w).sum(axis=0)
    return out


def stats_to_json(stats: dict[str, Stats]) -> dict[str, dict[str, Any]]:
    """``{feature: {stat: nested list}}`` for ``meta/stats.json``."""
    return {feat: {k: np.asarray(v).tolist() for k, v in s.items()} for feat, s in stats.items()}
