"""What a LeRobot v3.0 folder without DQ's sidecar (one LeRobot's own writer wrote) says about its
robomimic side: which obs key each column is, the env, the robot and the control rate.

* Column names: a vector ``observation.*`` feature whose ``names`` are ``"<key>.<element>"`` in one
  contiguous run per key (``robot0_eef_pos.x, robot0_eef_pos.y, ...``: what DQ's export writes,
  :func:`~dq_datasets.lerobot.layout.element_names`) is split back into those obs keys
  (:func:`named_columns`); any other ``names`` (none, LeRobot's ``<motor>.pos`` with one column per
  name, LeRobot's old ``{"motors": [...]}``) leave the feature whole.
* ``env_args``: robomimic's ``env_args`` (an object, or the JSON text robomimic stores) under the
  ``env_args`` key of ``meta/info.json``, where a converter can put it (LeRobot keeps unknown
  keys of ``info.json``). Without it the env is unknown (``env_name`` ``None``): the control rate
  is the folder's ``fps`` and the robot its ``robot_type`` (:func:`native_env_args`).
* :func:`native_task` / :func:`native_robot`: the task descriptor (or
  :class:`~dq_datasets.tasks.UnknownTaskError` saying what the folder lacks) and the robot's
  embodiment: robosuite's for a folder with robomimic ``env_args``, else the one ``robot_type``,
  the features' ``names`` and ``fps`` describe (:func:`native_embodiment`; a robot DQ ships no
  descriptor of gets one with ``known=False``).
* :func:`native_obs_name`: the obs key each feature is read under.

>>> named_columns({"dtype": "float32", "shape": [5],
...     "names": ["robot0_eef_pos.x", "robot0_eef_pos.y", "robot0_eef_pos.z", "g.left", "g.right"]})
{'robot0_eef_pos': (0, 3), 'g': (3, 5)}
>>> named_columns({"dtype": "float32", "shape": [2], "names": ["shoulder", "elbow"]}) is None
True
>>> named_columns({"dtype": "float32", "shape": [2], "names": ["shoulder_pan.pos", "elbow_flex.pos"]}) is None
True
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from dq_datasets.hdf5.layout import MAX_JSON_BYTES
from dq_datasets.lerobot.layout import INFO_PATH, STATS_PATH
from dq_datasets.lerobot.v21 import stats_from_episodes
from dq_datasets.robots import UnknownRobotError, robot_descriptor
from dq_embodiment.lerobot import embodiment_from_info
from dq_embodiment.robomimic import ROBOSUITE_ROBOTS
from dq_embodiment.schema import Embodiment, FieldNotFound
from dq_datasets.schema import MalformedDatasetError
from dq_datasets.tasks import TaskDescriptor, UnknownTaskError, task_descriptor

__all__ = ["ENV_ARGS_KEY", "carried_env_args", "named_columns", "native_embodiment", "native_env_args", "native_obs_name",
           "native_robot", "native_task"]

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
    if all(b - a == 1 for a, b in out.values()) and not all(n.endswith(".0") for n in names):
        return None  # one column per name (LeRobot's "<motor>.pos"): names of columns, not of obs keys
    return out


def native_obs_name(feature: str, image: bool = False) -> str:
    """The obs key a LeRobot feature becomes: ``observation.images.top`` -> ``top_image``;
    ``observation.state`` -> ``state``; openpi's ``state``, ``joint_position`` stay, its images
    (``image``, ``wrist_image``) keep a name ending in ``image``.

    >>> native_obs_name("observation.images.top"), native_obs_name("observation.environment_state")
    ('top_image', 'environment_state')
    >>> native_obs_name("state"), native_obs_name("exterior_image_1_left", image=True)
    ('state', 'exterior_image_1_left_image')
    """
    if not feature.startswith("observation."):
        name = feature.replace(".", "_")
        return name if not image or name.endswith("image") else f"{name}_image"
    rest = feature[len("observation."):]
    if rest.startswith("images."):
        return rest[len("images."):].replace(".", "_") + "_image"
    return rest.replace(".", "_")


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


def native_robot(env_args: dict[str, Any], root: Path, info: dict[str, Any] | None = None) -> Embodiment:
    """The robot of a folder with ``env_args`` from :func:`native_env_args`: robosuite's robot where
    the folder carries robomimic ``env_args`` or names a robosuite robot, else the embodiment its
    ``info`` (``meta/info.json``) and ``meta/stats.json`` describe (:func:`native_embodiment`)."""
    kwargs = env_args.get("env_kwargs")
    robots = kwargs.get("robots") if isinstance(kwargs, dict) else None
    robosuite = env_args.get("env_name") is not None or (isinstance(robots, list) and len(robots) == 1 and robots[0] in ROBOSUITE_ROBOTS)
    if robosuite:
        return robot_descriptor(env_args, source=str(root))
    if info is None:
        raise UnknownRobotError(f"{root}: {INFO_PATH} has no robot_type and no {ENV_ARGS_KEY!r}, so the robot is unknown")
    return native_embodiment(info, root)


def _stats(root: Path) -> dict[str, Any] | None:
    """``meta/stats.json``, else (a v2.1 folder) the per-episode statistics' min and max; ``None`` where neither is usable."""
    path = root / STATS_PATH
    try:
        if not path.is_file() or path.stat().st_size > MAX_JSON_BYTES:
            return stats_from_episodes(root)
        data = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return stats_from_episodes(root)
    return data if isinstance(data, dict) else stats_from_episodes(root)


def native_embodiment(info: dict[str, Any], root: Path) -> Embodiment:
    """The embodiment of a LeRobot folder (:func:`dq_embodiment.lerobot.embodiment_from_info` on its
    ``meta/info.json`` and ``meta/stats.json``), with each field's key the obs key the episodes
    are read under (:func:`native_obs_name`).

    A folder without an action feature raises :class:`UnknownRobotError`.
    """
    try:
        emb = embodiment_from_info(info, _stats(root), source=str(root))
    except FieldNotFound as exc:
        raise UnknownRobotError(str(exc)) from None
    feats = info.get("features") or {}
    obs = tuple(replace(f, key=native_obs_name(f.key, feats.get(f.key, {}).get("dtype") in ("image", "video"))) for f in emb.obs)
    return replace(emb, obs=obs)
