"""Review clips: a queued episode's camera frames as a short animated WebP for the person who
decides it, with a timeline strip under the frames.

The clip shows every image key of the demo side by side (nearest-neighbour enlarged to at least
:data:`MIN_WIDTH` pixels wide; a camera wider than :data:`MAX_TILE_WIDTH`, such as a real robot's
480x640 video decoded by the LeRobot reader, reduced by an integer factor with a box filter), at
most :data:`MAX_FRAMES` frames evenly taken over the episode,
played at :data:`FPS` frames per second. The strip under the frames plots the rubric stage
(``task_stages``, 0-4) over the steps, marks each finding that names a step (the camera-frame
rules) with a red line and its rule, lists the episode's other findings, and moves a cursor
with the frame shown. Frames are read one demo at a time; each clip is written atomically.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dq_datasets.atomic import atomic_write_bytes
from dq_datasets.protocol import EpisodeReader, open_reader

__all__ = ["FPS", "MAX_FRAMES", "MAX_TILE_WIDTH", "MIN_WIDTH", "Clip", "clip_steps", "dataset_image_keys", "reduce_factor",
           "write_clips"]

FPS = 6
MAX_FRAMES = 48
MIN_WIDTH = 160
MAX_TILE_WIDTH = 320  # pixels a camera's tile may be wide in a clip
_STRIP_H = 72  # pixels
_RUBRIC_MAX = 4


@dataclass(frozen=True)
class Clip:
    """One written clip: where, which steps it shows, its frame size ``(width, height)``."""

    demo: str
    path: Path
    steps: tuple[int, ...]
    size: tuple[int, int]
    keys: tuple[str, ...]


def dataset_image_keys(r: EpisodeReader, demo: str) -> list[str]:
    """The demo's camera keys: ``obs`` arrays of shape ``(T, H, W, 3)``."""
    return [k for k in r.obs_keys(demo) if len(s := r.shape(demo, f"obs/{k}")) == 4 and s[-1] == 3]


def clip_steps(n: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """The steps a clip of an ``n``-step episode shows: every ``ceil(n / max_frames)``-th from 0."""
    return np.arange(0, n, max(1, math.ceil(n / max_frames)))


def reduce_factor(width: int, max_width: int = MAX_TILE_WIDTH) -> int:
    """The integer factor a camera ``width`` pixels wide is reduced by to fit ``max_width``.

    >>> reduce_factor(640), reduce_factor(320), reduce_factor(84)
    (2, 1, 1)
    """
    return max(1, math.ceil(width / max_width))


def _reduced(frames: np.ndarray) -> np.ndarray:
    """``(n, H, W, 3)`` frames of a camera reduced by :func:`reduce_factor` (box filter, PIL)."""
    k = reduce_factor(frames.shape[2])
    if k == 1:
        return frames
    from PIL import Image

    return np.stack([np.asarray(Image.fromarray(np.ascontiguousarray(f)).reduce(k)) for f in frames])


def _strip(n: int, width: int, stages: np.ndarray | None, findings: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, float, float]:
    """The timeline as ``(H, width, 3)`` uint8 and the pixel x of step 0 and of step ``n - 1``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(width / dpi, _STRIP_H / dpi), dpi=dpi)  # drawn off-screen, pyplot's state untouched
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.06, 0.30, 0.92, 0.62))
    x = np.arange(n)
    if stages is not None and len(stages) == n:
        ax.step(x, np.asarray(stages, dtype=float), where="post", color="#2a6f66", lw=1.2)
    ax.set_xlim(0, max(n - 1, 1))
    ax.set_ylim(-0.3, _RUBRIC_MAX + 0.3)
    ax.set_yticks([0, _RUBRIC_MAX])
    ax.tick_params(labelsize=5, length=2, pad=1)
    ax.set_ylabel("stage", fontsize=5, labelpad=1)
    timed = [f for f in findings if isinstance(f.get("step"), int)]
    for f in timed:
        ax.axvline(int(f["step"]), color="#c0392b", lw=1)
        ax.text(int(f["step"]), _RUBRIC_MAX + 0.2, str(f.get("rule", "")), fontsize=5, color="#c0392b", va="top")
    rest = sorted({f"{f.get('gate')}.{f.get('rule')}" for f in findings if f not in timed})
    fig.text(0.06, 0.02, ("episode-wide: " + ", ".join(rest)) if rest else "step", fontsize=5, color="#555")
    canvas.draw()
    x0, _ = ax.transData.transform((0, 0))
    x1, _ = ax.transData.transform((max(n - 1, 1), 0))
    rgba = np.asarray(canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[..., :3]), float(x0), float(x1)


def _clip_frames(r: EpisodeReader, demo: str, keys: Sequence[str], findings: Sequence[Mapping[str, Any]],
                 max_frames: int) -> tuple[list[np.ndarray], np.ndarray]:
    n = r.num_samples(demo)
    steps = clip_steps(n, max_frames)
    tiles = [_reduced(np.asarray(r.array(demo, f"obs/{k}"))[steps]) for k in keys]  # one key of one demo at a time
    height = max(t.shape[1] for t in tiles)
    tiles = [np.pad(t, ((0, 0), (0, height - t.shape[1]), (0, 0), (0, 0))) for t in tiles]
    row = np.concatenate(tiles, axis=2)
    scale = max(1, math.ceil(MIN_WIDTH / row.shape[2]))
    row = row.repeat(scale, axis=1).repeat(scale, axis=2)
    stages = r.array(demo, "task_stages") if r.has(demo, "task_stages") else None
    strip, x0, x1 = _strip(n, row.shape[2], stages, findings)
    frames = []
    for i, s in enumerate(steps):
        below = strip.copy()
        cx = int(round(x0 + (x1 - x0) * s / max(n - 1, 1)))
        below[:, max(cx - 1, 0):cx + 1] = (40, 40, 40)
        frames.append(np.concatenate([row[i], below], axis=0))
    return frames, steps


def write_clips(dataset: str | Path, items: Mapping[str, Sequence[Mapping[str, Any]]], out_dir: str | Path, *,
                max_frames: int = MAX_FRAMES) -> list[Clip]:
    """A clip ``<out_dir>/<demo>.webp`` per demo of ``items`` (demo -> its findings, as the
    results JSON records them) that has camera frames; demos without any are left out, and so
    is the folder when no demo has frames."""
    from PIL import Image

    out = Path(out_dir)
    clips = []
    with open_reader(dataset) as r:
        for demo, findings in items.items():
            keys = dataset_image_keys(r, demo)
            if not keys:
                continue
            frames, steps = _clip_frames(r, demo, keys, findings, max_frames)
            images = [Image.fromarray(f) for f in frames]
            buf = io.BytesIO()
            images[0].save(buf, format="WEBP", save_all=True, append_images=images[1:], duration=round(1000 / FPS),
                           loop=0, quality=70, method=4)
            out.mkdir(parents=True, exist_ok=True)
            path = atomic_write_bytes(out / f"{demo}.webp", buf.getvalue())
            h, w = frames[0].shape[:2]
            clips.append(Clip(demo, path, tuple(int(s) for s in steps), (w, h), tuple(keys)))
    return clips
