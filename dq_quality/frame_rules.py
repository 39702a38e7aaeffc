"""Gate 1's camera-frame rules (the quality-metrics article: gate 1 "verifies camera frames are
non-blank"), on one demo's frames of one image key as read from the file.

* ``black_frames``: a frame whose mean intensity (0-255) is below ``black_frame_mean``: a dark,
  covered or unplugged camera.
* ``blank_frames``: a frame, not black, whose pixel standard deviation is below
  ``blank_frame_std``: a near-constant picture.
* ``frozen_frames``: ``frozen_frame_steps`` or more consecutive frames, each within
  ``frozen_frame_diff`` (mean absolute pixel difference, 0-255) of the one before, while the
  robot's joints travel more than ``frozen_frame_motion_rad`` over them (summed per-step largest
  joint change): a stalled camera stream. A robot standing still, whose picture rightly stays the
  same, is not flagged. Without joint positions the motion is unknown and such a run goes to
  review.

The statistics are taken over blocks of frames, so one demo's frames are never all widened to
floating point at once. Each :class:`FrameDefect` names the key and the first step it concerns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from dq_quality.presets import Thresholds

__all__ = ["FrameDefect", "FrameStats", "frame_defects", "frame_stats"]

_BLOCK = 64  # frames widened to float at a time


@dataclass(frozen=True)
class FrameStats:
    """Per-frame mean and standard deviation, and each frame's mean absolute difference from the
    one before (``diff[0]`` is NaN)."""

    mean: np.ndarray
    std: np.ndarray
    diff: np.ndarray


@dataclass(frozen=True)
class FrameDefect:
    rule: str
    key: str
    step: int
    measured: float
    threshold: float
    detail: str
    action: Literal["reject", "review"] = "reject"


def frame_stats(frames: np.ndarray) -> FrameStats:
    """:class:`FrameStats` of ``(T, H, W, C)`` frames."""
    n = len(frames)
    mean, std, diff = np.empty(n), np.empty(n), np.full(n, np.nan)
    prev = None
    for a in range(0, n, _BLOCK):
        block = np.asarray(frames[a:a + _BLOCK]).reshape(min(_BLOCK, n - a), -1).astype(np.float32)
        mean[a:a + len(block)] = block.mean(axis=1)
        std[a:a + len(block)] = block.std(axis=1)
        stacked = block if prev is None else np.concatenate([prev, block])
        d = np.abs(stacked[1:] - stacked[:-1]).mean(axis=1)
        diff[a + (0 if prev is not None else 1):a + len(block)] = d
        prev = block[-1:]
    return FrameStats(mean, std, diff)


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of each run of True in ``flags``."""
    padded = np.concatenate([[False], flags, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _joint_motion(joints: np.ndarray | None, n: int) -> np.ndarray | None:
    """Per step the largest joint change to the next step; None without usable joint positions."""
    if joints is None or np.ndim(joints) != 2 or len(joints) != n or not np.shape(joints)[1]:
        return None
    q = np.asarray(joints, dtype=np.float64)
    return np.abs(np.diff(q, axis=0)).max(axis=1) if np.isfinite(q).all() else None


def frame_defects(frames: np.ndarray, key: str, t: Thresholds, joints: np.ndarray | None = None,
                  where: str = "") -> list[FrameDefect]:
    """The camera-frame rules on ``frames`` (``(T, H, W, C)`` uint8) of image key ``key``;
    ``joints`` the demo's ``(T, n)`` joint positions (None where the file has none); ``where``
    (file and demo) begins each detail."""
    if not len(frames):
        return []
    s = frame_stats(frames)
    at = f"{where}: obs[{key!r}]" if where else f"obs[{key!r}]"
    out: list[FrameDefect] = []
    black = s.mean < t.black_frame_mean
    blank = (s.std < t.blank_frame_std) & ~black
    for rule, flags, value, limit, what in (
            ("black_frames", black, s.mean, t.black_frame_mean, "mean intensity"),
            ("blank_frames", blank, s.std, t.blank_frame_std, "pixel std")):
        steps = np.flatnonzero(flags)
        if steps.size:
            out.append(FrameDefect(rule, key, int(steps[0]), float(steps.size), 0.0,
                                   f"{at}: {steps.size} {rule.split('_')[0]} frame(s) ({what} < {limit:g}), "
                                   f"first at step {steps[0]} ({what} {float(value[steps[0]]):.3g})"))
    still = (s.diff <= t.frozen_frame_diff) & ~black & ~blank  # a dark or blank stretch is its own defect
    motion = _joint_motion(joints, len(frames))
    for start, stop in _runs(still):
        first = start - 1  # the frame the stalled ones repeat
        length = stop - first
        if length < t.frozen_frame_steps:
            continue
        span = f"steps {first}-{stop - 1}"
        if motion is None:
            out.append(FrameDefect("frozen_frames", key, first, float(length), float(t.frozen_frame_steps),
                                   f"{at}: {length} frames alike ({span}); robot motion unknown (no joint "
                                   "positions): a person must look", "review"))
            continue
        moved = float(motion[first:stop - 1].sum())
        if moved > t.frozen_frame_motion_rad:
            out.append(FrameDefect("frozen_frames", key, first, float(length), float(t.frozen_frame_steps),
                                   f"{at}: {length} frames alike ({span}) while the joints moved {moved:.3g} rad: "
                                   f"frozen camera from step {first}"))
    return out
