"""What a LeRobot v3.0 folder without DQ's sidecar (one LeRobot's own writer wrote) says about its
robomimic side: which obs key each column is, the env, the robot and the control rate.

* Column names: a vector ``observation.*`` feature whose ``names`` are ``"<key>.<element>"`` in one
  contiguous run per key (``robot0_eef_pos.x, robot0_eef_pos.y, ...``: what DQ's export writes,
  :func:`~dq_datasets.lerobot.layout.element_names`) is split back into those obs keys
  (:func:`named_columns`); any other ``names`` (none, motor names, LeRobot's old
  ``{"motors": [...]}``) leave the feature whole.
* ``env_args``: robomimic's ``env_args`` (an object, or the JSON text robomimic stores) under the
  ``env_args`` key of ``meta/info.json``, where a converter can put it (LeRobot keeps unknown
  keys of ``info.json``). Without it the env is unknown (``env_name`` ``None``): the control rate
  is the folder's ``fps`` and the robot its ``robot_type`` (:func:`native_env_args`).
* :func:`native_task` / :func:`native_robot`: the task and robot descriptors, or
  :class:`~dq_datasets.tasks.UnknownTaskError` / :class:`~dq_datasets.robots.UnknownRobotError`
  saying what the folder lacks.

>>> named_columns({"dtype": "float32", "shape": [5],
...     "names": ["robot0_eef_pos.x", "robot0_eef_pos.y", "robot0_eef_pos.z", "g.left", "g.right"]})
{'robot0_eef_pos': (0, 3), 'g': (3, 5)}
>>> named_columns({"dtype": "float32", "shape": [2], "names": ["shoulder", "elbow"]}) is None
True
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dq_datasets.lerobot.layout import INFO_PATH
from dq_datasets.robots import RobotDescriptor, UnknownRobotError, robot_descriptor
from dq_datasets.schema import MalformedDatasetError
from dq_datasets.tasks import TaskDescriptor, UnknownTaskError, task_descriptor

__all__ = ["ENV_ARGS_KEY", "carried_env_args", "named_columns", "native_env_args", "native_robot", "native_task"]

ENV_ARGS_KEY = "env_args"  # the key of meta/info.json that carries robomimic's env_args


def named_columns(spec: dict[str, Any]) -> dict[str, tuple[int, int]] | None:
    """``obs key -> (start, stop)`` columns of a vector feature (its ``spec`` in info.json) when its ``names`` say
    which columns are which key (``"<key>.<element>"``, one contiguous run per key, one name per
    column); else ``None``."""
    names, shape = spec.get("names"), spec.get("shape")
    if not isinstance(names, list) or not isinstance(shape, list) or len(shape) != 1 or len(names) != shape[0] or not names:
        return None
    out: dict[str, tuple[int, int]] = {}
    prev = None
    for i, name in enumerate(names):
        if not isinstance(name, str) or "." not in name:
            return None
        key, element = name.rsplit(".", 1)
        if not key or not element:
            return None
        if key != prev:
            if key in out:  # the key's columns come in two runs: the names do not say a split
                return None
            out[key] = (i, i + 1)
        else:
            out[key] = (out[key][0], i + 1)
        prev = key
    return out


def carried_env_args(info: dict[str, Any], root: Path) -> dict[str, Any] | None:
    """robomimic's ``env_args`` carried in ``meta/info.json`` (an object or its JSON text), or
    ``None``; a value that is neither raises :class:`MalformedDatasetError`."""
    value = info.get(ENV_ARGS_KEY)
    if value is None:
        return None
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except ValueError as exc:
            raise MalformedDatasetError(str(root), f"env_args is not valid JSON ({exc})", field=f"{INFO_PATH}:{ENV_ARGS_KEY}") from exc
    if not isinstance(value, dict) or not isinstance(value.get("env_name"), str):
        raise MalformedDatasetError(str(root), "env_args must be robomimic's env_args: an object with an env_name string",
                                    field=f"{INFO_PATH}:{ENV_ARGS_KEY}")
    return value


def native_env_args(info: dict[str, Any], root: Path) -> dict[str, Any]:
    """The folder's ``env_args``: those it carries (:func:`carried_env_args`), else ones with the
    env unknown, ``env_kwargs`` of ``control_freq`` = ``fps`` and ``robots`` = ``robot_type``
    (split at ``+``, as DQ's export joins several robots), and the LeRobot facts under ``lerobot``."""
    carried = carried_env_args(info, root)
    if carried is not None:
        return carried
    kwargs: dict[str, Any] = {"control_freq": info["fps"]}
    robot_type = info.get("robot_type")
    if isinstance(robot_type, str) and robot_type.strip():
        kwargs["robots"] = robot_type.split("+")
    return {"env_name": None, "env_version": None, "type": None, "env_kwargs": kwargs,
            "lerobot": {"robot_type": robot_type, "codebase_version": info["codebase_version"], "source": str(root)}}


def native_task(env_args: dict[str, Any], root: Path) -> TaskDescriptor:
    """The task of a folder with ``env_args`` from :func:`native_env_args`."""
    if env_args.get("env_name") is None:
        raise UnknownTaskError(f"{root}: a LeRobot folder without robomimic env_args (no DQ sidecar, no "
                               f"{ENV_ARGS_KEY!r} in {INFO_PATH}), so the task is unknown; pass task=")
    return task_descriptor(env_args, source=str(root))


def native_robot(env_args: dict[str, Any], root: Path) -> RobotDescriptor:
    """The robot of a folder with ``env_args`` from :func:`native_env_args`."""
    kwargs = env_args.get("env_kwargs")
    if env_args.get("env_name") is None and not (isinstance(kwargs, dict) and kwargs.get("robots")):
        raise UnknownRobotError(f"{root}: {INFO_PATH} has no robot_type and no {ENV_ARGS_KEY!r}, so the robot is unknown")
    return robot_descriptor(env_args, source=str(root))
