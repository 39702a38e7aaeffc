"""What an export will write: features, where each robomimic field goes, fps and task (no data read).

:func:`make_plan` inspects dataset shapes and dtypes of the selected demos (HDF5 metadata only)
and decides, once for the whole export, the LeRobot features and the sidecar columns, so every
data file has the same schema.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from dq_datasets.hdf5 import RobomimicReader
from dq_datasets.hdf5.bulk import DemoReads
from dq_datasets.lerobot.layout import ACTION_NAMES_7, DEFAULT_FEATURES, element_names
from dq_datasets.schema import MalformedDatasetError, MissingFieldError
from dq_errors import InvalidArgument

__all__ = ["DEFAULT_STATE_KEYS", "ENV_STATE_KEY", "TASK_TEXT", "Plan", "make_plan", "image_feature_name"]

# robomimic's low-dim policies observe these (FORMATS.md); "object" is also the environment state.
DEFAULT_STATE_KEYS: tuple[str, ...] = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object")
ENV_STATE_KEY = "object"
TASK_TEXT = {
    "NutAssemblySquare": "Pick up the square nut and place it on the square peg.",
    "Lift": "Lift the cube.",
    "PickPlaceCan": "Pick up the can and place it in its bin.",
    "ToolHang": "Assemble the frame and hang the tool on it.",
    "TwoArmTransport": "Transport the hammer from one bin to the other.",
}
# Per-step fields besides actions/rewards/dones/obs that go to the sidecar when present.
OPTIONAL_STEPS = ("states", "executed_actions", "successes", "task_stages")


def image_feature_name(key: str) -> str:
    """``agentview_image`` -> ``observation.images.agentview``.

    >>> image_feature_name("robot0_eye_in_hand_image")
    'observation.images.robot0_eye_in_hand'
    """
    return "observation.images." + (key[: -len("_image")] if key.endswith("_image") and len(key) > 6 else key)


@dataclass(frozen=True)
class Plan:
    """Decisions of one export (see :func:`make_plan`); frozen once made."""

    demos: list[str]
    fps: int
    task: str
    robot_type: str | None
    float_dtype: str
    state_keys: list[str]
    state_slices: dict[str, tuple[int, int]]
    env_state_key: str | None
    image_keys: dict[str, str]  # obs key -> feature name
    obs_dtypes: dict[str, str]
    obs_shapes: dict[str, list[int]]
    features: dict[str, dict[str, Any]]
    steps: dict[str, dict[str, Any]]  # sidecar per-step column -> {"shape", "dtype"}
    has_next_obs: bool
    field_dtypes: dict[str, str] = field(default_factory=dict)  # actions/rewards/dones as stored
    notes: list[str] = field(default_factory=list)


def _fps(env_args: dict[str, Any] | None, fps: int | None, path: str) -> int:
    if fps is not None:
        if isinstance(fps, bool) or not isinstance(fps, int) or fps <= 0:
            raise InvalidArgument(f"fps must be a positive int, got {fps!r}")
        return fps
    freq = ((env_args or {}).get("env_kwargs") or {}).get("control_freq")
    if freq is None:
        raise MalformedDatasetError(path, "no env_kwargs.control_freq to take the fps from; pass fps=", field="@env_args")
    if float(freq) != int(freq) or int(freq) <= 0:
        raise MalformedDatasetError(path, f"control_freq {freq!r} is not a positive integer (LeRobot fps is an int); pass fps=", field="@env_args")
    return int(freq)


def _task(env_args: dict[str, Any] | None, task: str | None) -> str:
    if task is not None:
        if not isinstance(task, str) or not task.strip():
            raise InvalidArgument(f"task must be a non-empty string, got {task!r}")
        return task
    name = (env_args or {}).get("env_name")
    return TASK_TEXT.get(str(name), str(name)) if name else "robomimic demonstration"


def _robot_type(env_args: dict[str, Any] | None, robot_type: str | None) -> str | None:
    if robot_type is not None:
        return robot_type
    robots = ((env_args or {}).get("env_kwargs") or {}).get("robots")
    if isinstance(robots, str):
        return robots
    if isinstance(robots, list) and robots and all(isinstance(r, str) for r in robots):
        return "+".join(robots)
    return None


def _vec(dtype: str, width: int, names: list[str] | None) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [width], "names": names}


def make_plan(
    reader: RobomimicReader,
    reads: DemoReads,
    demos: Sequence[str],
    *,
    state_keys: Sequence[str],
    env_state_key: str | None,
    task: str | None,
    fps: int | None,
    precision: Literal["float64", "float32"],
    images: bool,
    robot_type: str | None,
) -> Plan:
    """Decide features and sidecar columns for exporting ``demos`` of ``reader`` (``reads``: bulk reads of them).

    Every demo must have the same obs keys with the same per-step shapes and dtypes, and the
    ``state_keys`` must be float observations; otherwise :class:`MalformedDatasetError` /
    :class:`MissingFieldError` name the demo and key.
    """
    path = str(reader.path)
    if precision not in ("float64", "float32"):
        raise InvalidArgument(f"precision {precision!r}: use 'float64' (exact) or 'float32' (LeRobot's usual)")
    if not demos:
        raise InvalidArgument(f"{path}: nothing to export (no demos selected)")
    first = demos[0]
    keys = reader.obs_keys(first)
    dtypes = {k: reader.dataset(first, f"obs/{k}").dtype for k in keys}
    shapes = {k: list(reader.dataset(first, f"obs/{k}").shape[1:]) for k in keys}
    act = reader.dataset(first, "actions")
    present: set[str] = set()
    has_next = False
    # Cheap per-demo checks (link tables, counts only): the export opens every expected key of
    # each demo as it reads it, so the same count means the same keys.
    for demo in demos:
        members = reads.members(demo)
        for f in ("actions", "rewards", "dones"):
            if f not in members.names:
                why = "every demo needs actions" if f == "actions" else "LeRobot's next.reward/next.done need it (robosuite collection files lack it)"
                raise MissingFieldError(path, demo, f, why)
        n_obs, n_next = members.obs, members.next_obs
        if n_obs != len(keys) or n_next not in (0, len(keys)):
            other = reader.obs_keys(demo)
            nxt = reader.obs_keys(demo, "next_obs")
            group, found = ("obs", other) if n_obs != len(keys) else ("next_obs", nxt)
            raise MalformedDatasetError(path, f"{group} keys {found} differ from {first}'s obs keys {keys}; export demos with the same keys",
                                        demo, group)
        has_next = has_next or n_next > 0
        present |= {f for f in OPTIONAL_STEPS if f in members.names}
    fdt = np.dtype(precision)
    state_keys = list(state_keys)
    slices: dict[str, tuple[int, int]] = {}
    names: list[str] = []
    for k in state_keys:
        if k not in dtypes:
            raise MissingFieldError(path, first, f"obs/{k}", f"state key not in this file; obs keys: {keys}")
        if dtypes[k].kind != "f" or len(shapes[k]) != 1:
            raise MalformedDatasetError(path, f"a state key must be a float vector per step, got {dtypes[k]} {shapes[k]}", first, f"obs/{k}")
        start = len(names)
        names += element_names(k, shapes[k][0])
        slices[k] = (start, len(names))
    features: dict[str, dict[str, Any]] = {}
    if state_keys:
        features["observation.state"] = _vec(precision, len(names), names)
    env_key = env_state_key if env_state_key in dtypes else None
    if env_key is not None:
        if dtypes[env_key].kind != "f" or len(shapes[env_key]) != 1:
            raise MalformedDatasetError(path, "the environment state must be a float vector per step", first, f"obs/{env_key}")
        features["observation.environment_state"] = _vec(precision, shapes[env_key][0], element_names(env_key, shapes[env_key][0]))
    image_keys = {}
    if images:
        image_keys = {k: image_feature_name(k) for k in keys if dtypes[k] == np.uint8 and len(shapes[k]) == 3 and shapes[k][2] == 3}
    for k, name in image_keys.items():
        features[name] = {"dtype": "image", "shape": shapes[k], "names": ["height", "width", "channels"]}
    width = int(act.shape[1])
    features["action"] = _vec(precision, width, ACTION_NAMES_7 if width == 7 else [f"a{i}" for i in range(width)])
    features["next.reward"] = {"dtype": precision, "shape": [1], "names": None}
    features["next.done"] = {"dtype": "bool", "shape": [1], "names": None}
    features.update({k: dict(v) for k, v in DEFAULT_FEATURES.items()})

    steps: dict[str, dict[str, Any]] = {}
    # Originals of fields whose LeRobot copy cannot be cast back exactly (float32 precision).
    rounded = [k for k in slices if not np.can_cast(dtypes[k], fdt, "safe")]
    if env_key is not None and env_key not in slices and not np.can_cast(dtypes[env_key], fdt, "safe"):
        rounded.append(env_key)
    covered = set(slices) | set(image_keys) | ({env_key} if env_key else set())
    for k in keys:
        if k not in covered or k in rounded:
            steps[f"obs/{k}"] = {"shape": shapes[k], "dtype": dtypes[k].str}
    for f in ("actions", "rewards"):
        ds = reader.dataset(first, f)
        if not np.can_cast(ds.dtype, fdt, "safe"):
            steps[f] = {"shape": list(ds.shape[1:]), "dtype": ds.dtype.str}
    for f in sorted(present):
        ds = reader.dataset(next(d for d in demos if reader.has(d, f)), f)
        steps[f] = {"shape": list(ds.shape[1:]), "dtype": ds.dtype.str}
    notes = []
    if precision == "float32":
        notes.append("float32 features; the float64 originals travel in the sidecar (meta/dq/steps)")
    if image_keys:
        notes.append("images stored as lossless PNG image features; video encoding is not implemented")
    return Plan(
        demos=list(demos), fps=_fps(reader.env_args, fps, path), task=_task(reader.env_args, task),
        robot_type=_robot_type(reader.env_args, robot_type), float_dtype=precision, state_keys=state_keys,
        state_slices=slices, env_state_key=env_key, image_keys=image_keys,
        obs_dtypes={k: v.str for k, v in dtypes.items()}, obs_shapes=shapes, features=features, steps=steps,
        has_next_obs=has_next, notes=notes,
        field_dtypes={f: reader.dataset(first, f).dtype.str for f in ("actions", "rewards", "dones")},
    )
