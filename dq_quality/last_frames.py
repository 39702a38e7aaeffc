"""The last ``k`` camera frames of an episode, for an image success classifier.

Success is a property of where an episode ends, so an image classifier looks at its last frames
only. Where the episode carries the camera's frames (``obs/<camera>_image``, as ``dq render``
writes them) their last ``k`` are taken as stored; otherwise the last ``k`` stored states are
rendered, the same way ``dq render`` renders every one (:func:`dq_rollouts.frames.frames_at`:
``reset_to(states[t])`` in the task's env of the DQ suite with that camera on, the episode's
``@model_file`` loaded first where it has one), so a rendered file and its source give the same
frames. Rendering ``k`` states costs ``k`` frames, not the episode's length.
"""

from __future__ import annotations

import numpy as np

from dq_datasets.schema import EpisodeRecord
from dq_datasets.tasks import TaskDescriptor

__all__ = ["image_key", "last_frames"]


def image_key(camera: str) -> str:
    """robomimic's observation key of ``camera``'s RGB frames."""
    return f"{camera}_image"


def last_frames(ep: EpisodeRecord, task: TaskDescriptor | None, camera: str, size: int, k: int) -> np.ndarray | None:
    """``uint8 (min(k, T), H, W, 3)``: the stored frames of ``camera`` when the episode has them
    (at their stored size), else its last states rendered at ``size``; None where neither can be
    had (no frames, and no states or no known task to render them in)."""
    obs = ep.obs or {}
    key = image_key(camera)
    if key in obs:
        frames = np.asarray(obs[key])
        return frames[-k:] if frames.ndim == 4 and frames.shape[-1] == 3 and len(frames) else None
    if ep.states is None or not len(ep.states) or task is None:
        return None
    from dataclasses import replace

    from dq_rollouts.jobs import EnvSpec
    from dq_rollouts.frames import frames_at
    from dq_rollouts.worker import make_env

    spec = replace(EnvSpec.from_env_args({"env_name": task.env_name}, None), cameras=(camera,), camera_size=size)
    env = make_env(spec).unwrapped
    return frames_at(env, np.asarray(ep.states)[-k:], ep.model_file)[key]
