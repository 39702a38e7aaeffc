"""Coverage samplers: choose ``n`` episodes of a view; each returns a new view (seeded, deterministic).

* :func:`k_center` - greedy k-center (farthest-point) selection maximising state coverage: each
  episode is described by its state trajectory (end-effector position + object state, seed 001
  section 3.4) resampled to a fixed number of points; the next pick is the episode farthest from
  everything picked so far (Gonzalez's 2-approximation of the k-center problem).
* :func:`stratified_start` - stratified over the object start-position grid: round-robin over
  the grid cells, a seeded random episode from each cell in turn.
* :func:`operator_balanced` - the same number of episodes from each operator (seeded).

scipy has no k-center routine; the greedy loop is a few vectorised lines, written here.
"""

from __future__ import annotations

from collections import defaultdict
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dq_datasets.views import DatasetView

__all__ = ["k_center", "stratified_start", "operator_balanced", "episode_descriptors", "start_positions"]

# Square nut placement range (robosuite NutAssemblySquare, see shared/DESIGN.md).
SQUARE_START_X = (-0.115, -0.11)
SQUARE_START_Y = (0.11, 0.225)
NUT_POS = slice(7, 10)  # object = [nut_to_eef_pos 3, nut_to_eef_quat 4, nut_pos 3, nut_quat 4]


def _check(view: DatasetView, n: int) -> None:
    if int(n) != n or n < 0 or n > len(view):
        raise ValueError(f"n must be an integer in [0, {len(view)}], got {n!r}")


def episode_descriptors(view: DatasetView, points: int = 16) -> np.ndarray:
    """``(len(view), points * d)``: each episode's eef-pos + object state resampled to ``points``."""
    rows = []
    for _, a in view.arrays(["obs/robot0_eef_pos", "obs/object"]):
        s = np.concatenate([a["obs/robot0_eef_pos"], a["obs/object"]], axis=1)
        idx = np.linspace(0, len(s) - 1, points)
        lo = np.floor(idx).astype(int)
        hi = np.minimum(lo + 1, len(s) - 1)
        w = (idx - lo)[:, None]
        rows.append(((1 - w) * s[lo] + w * s[hi]).ravel())
    return np.stack(rows)


def k_center(view: DatasetView, n: int, seed: int = 0, points: int = 16) -> DatasetView:
    """Greedy farthest-point selection of ``n`` episodes (first pick seeded)."""
    _check(view, n)
    if n == 0:
        return view.take([])
    x = episode_descriptors(view, points)
    picked = [int(np.random.default_rng(seed).integers(len(x)))]
    dist = np.linalg.norm(x - x[picked[0]], axis=1)
    while len(picked) < n:
        nxt = int(np.argmax(dist))  # ties: lowest index, so deterministic
        picked.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(x - x[nxt], axis=1))
    names = view.names
    return view.take([names[i] for i in picked])


def start_positions(view: DatasetView) -> np.ndarray:
    """``(len(view), 2)`` object start xy (the nut position in the first observation)."""
    return np.stack([a["obs/object"][0, NUT_POS][:2] for _, a in view.arrays(["obs/object"])])


def stratified_start(
    view: DatasetView,
    n: int,
    seed: int = 0,
    grid: tuple[int, int] = (2, 5),
    x_range: tuple[float, float] = SQUARE_START_X,
    y_range: tuple[float, float] = SQUARE_START_Y,
) -> DatasetView:
    """Round-robin over start-position cells (``grid`` = x bins, y bins), a random episode each."""
    _check(view, n)
    xy = start_positions(view)
    gx = np.clip(((xy[:, 0] - x_range[0]) / (x_range[1] - x_range[0]) * grid[0]).astype(int), 0, grid[0] - 1)
    gy = np.clip(((xy[:, 1] - y_range[0]) / (y_range[1] - y_range[0]) * grid[1]).astype(int), 0, grid[1] - 1)
    return _round_robin(view, list(zip(gx.tolist(), gy.tolist())), n, seed)


def operator_balanced(view: DatasetView, n: int, seed: int = 0) -> DatasetView:
    """Round-robin over operators (the ``operator`` column), a random episode of each in turn."""
    _check(view, n)
    ops = view.table()["operator"].fillna("unknown").tolist()
    return _round_robin(view, ops, n, seed)


def _round_robin(view: DatasetView, groups: list, n: int, seed: int) -> DatasetView:
    rng = np.random.default_rng(seed)
    members: dict = defaultdict(list)
    for i, g in enumerate(groups):
        members[g].append(i)
    queues = [list(rng.permutation(members[g])) for g in sorted(members, key=str)]
    picked: list[int] = []
    while len(picked) < n:
        for q in queues:
            if q and len(picked) < n:
                picked.append(int(q.pop()))
    names = view.names
    return view.take([names[i] for i in sorted(picked)])
