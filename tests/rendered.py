"""A small robomimic file with real camera frames: Square episodes recorded with random actions
on the real simulator, rendered offscreen (``gym.make(..., cameras=..., camera_size=...)``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import dq_envs  # noqa: F401  (registers DQ/*)
from dq_datasets.hdf5 import RobomimicWriter
from dq_wrappers import RecordEpisodes


def record_rendered(path: Path, lengths: Sequence[int] = (14, 9, 11), size: int = 32, camera: str = "agentview") -> Path:
    """Write ``len(lengths)`` demos of those lengths with ``obs/<camera>_image`` uint8 ``(T, size, size, 3)``."""
    env: Any = gym.make("DQ/Square-v0", cameras=(camera,), camera_size=size)
    try:
        with RobomimicWriter(path, env.unwrapped.env_metadata()) as writer:
            rec = RecordEpisodes(env, writer)
            for i, n in enumerate(lengths):
                rec.reset(seed=i)
                for a in np.random.default_rng(i).uniform(-1, 1, size=(n, 7)):
                    rec.step(a)
                rec.end_episode()
            writer.write_mask("train", [f"demo_{i}" for i in range(len(lengths) - 1)])
    finally:
        env.close()
    return path
