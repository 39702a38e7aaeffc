"""Camera frames of an env at stored simulator states: what ``dq render`` writes for each demo and
what the quality gates' last-frame checks look at (:mod:`dq_quality.last_frames`)."""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

__all__ = ["frames_at"]

# env -> (its sim, the model XML loaded into it by frames_at): every demo of a DQ collection has
# the same @model_file, which differs from the env's own XML text, so without this each demo
# would recompile it. robosuite builds a new sim when it loads a model, so an env reset to its
# own model since then no longer matches.
_LOADED: weakref.WeakKeyDictionary[Any, tuple[Any, str]] = weakref.WeakKeyDictionary()


def frames_at(env: Any, states: np.ndarray, model: str | None = None) -> dict[str, np.ndarray]:
    """The camera frames of ``env`` (an unwrapped DQ env with cameras on) at each of ``states``:
    ``{<camera>_image: uint8 (len(states), H, W, 3), ...}``, each rendered after
    ``reset_to(states[t])``; ``model`` (a demo's ``@model_file``) is loaded first where it differs
    from the env's current model."""
    loaded = _LOADED.get(env)
    if model is not None and not (loaded is not None and loaded[0] is env.sim and loaded[1] == model):
        if model != env.get_model_xml():
            env.reset_to(states[0], model_xml=model)
        _LOADED[env] = (env.sim, model)
    keys = env.image_keys
    frames = {k: np.empty((len(states), *env.observation_space[k].shape), dtype=np.uint8) for k in keys}
    for t in range(len(states)):
        obs, _ = env.reset_to(states[t])
        for k in keys:
            frames[k][t] = obs[k]
    return frames
