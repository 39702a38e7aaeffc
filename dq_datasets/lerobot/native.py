"""What a LeRobot v3.0 folder without DQ's sidecar (one LeRobot's own writer wrote) says about its
robomimic side: which obs key each column is, the env, the robot and the control rate.

* Column names: a vector ``observation.*`` feature whose ``names`` are ``"<key>.<element>"`` in one
  contiguous run per key (``robot0_eef_pos.x, robot0_eef_pos.y, ...``: what DQ's export writes,
  :func:`~dq_datasets.lerobot.layout.element_names`) is split back into those obs keys
  (:func:`named_columns`); any other ``names`` (none, LeRobot's ``<motor>.pos`` with one column per
  name, LeRobot's old ``{"motors": [...]}``) leave the feature whole.
* ``env_args``: robomimic's ``env_args`` (an object, or the JSON text robomimic stores) under the
  ``env_args`` key of ``meta/info.json``, where a converter can put it (LeRobot keeps unknown
  keys of ``info.json``): :func:`carried_env_args`. Without them the env is unknown.
* :func:`native_task`, :func:`native_robot`, each read from ``info.json`` directly: the task
  descriptor (or :class:`~dq_datasets.tasks.UnknownTaskError` saying what the folder lacks) and
  the robot's embodiment (robosuite's for a folder with robomimic ``env_args`` or a robosuite
  ``robot_type``, at its ``fps``; else the one ``robot_type``, the features' ``names`` and ``fps``
  describe: :func:`native_embodiment`, a robot DQ ships no descriptor of gets one with
  ``known=False``).
* :func:`native_env_args`: the ``env_args`` the folder reads as and an HDF5 file imported from it
  records: those it carries, else ones with the env unknown, ``control_freq`` = ``fps`` (the
  rate a view over the folder uses) and ``robots`` = ``robot_type``.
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

__all__ = ["ENV_ARGS_KEY", "carried_env_args", "named_columns", "native_embodiment", "native_env_args",
           "native_obs_name", "native_robot", "native_task"]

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


def _robot_names(info: dict[str, Any]) -> list[str] | None:
    """``robot_type`` split at ``+`` (DQ's export joins several robots so), or ``None`` where it names none."""
    robot_type = info.get("robot_type")
    return robot_type.split("+") if isinstance(robot_type, str) and robot_type.strip() else None


def native_env_args(info: dict[str, Any], root: Path) -> dict[str, Any]:
    """The ``env_args`` an HDF5 file imported from the folder records: those it carries
    (:func:`carried_env_args`), else ones with the env unknown, ``env_kwargs`` of ``control_freq`` =
    ``fps`` and ``robots`` = ``robot_type`` (split at ``+``), and the LeRobot facts under ``lerobot``."""
    carried = carried_env_args(info, root)
    if carried is not None:
        return carried
    kwargs: dict[str, Any] = {"control_freq": info["fps"]}
    robots = _robot_names(info)
    if robots is not None:
        kwargs["robots"] = robots
    return {"env_name": None, "env_version": None, "type": None, "env_kwargs": kwargs,
            "lerobot": {"robot_type": info.get("robot_type"), "codebase_version": info["codebase_version"], "source": str(root)}}


def native_task(info: dict[str, Any], root: Path) -> TaskDescriptor:
    """The task of a folder whose ``info`` (``meta/info.json``) carries robomimic ``env_args``;
    :class:`UnknownTaskError` for one without."""
    carried = carried_env_args(info, root)
    if carried is None:
        raise UnknownTaskError(f"{root}: a LeRobot folder without robomimic env_args (no DQ sidecar, no "
                               f"{ENV_ARGS_KEY!r} in {INFO_PATH}), so the task is unknown; pass task=")
    return task_descriptor(carried, source=str(root))


def native_robot(info: dict[str, Any], root: Path) -> Embodiment:
    """The robot of a folder with ``info`` (``meta/info.json``): robosuite's robot where the folder
    carries robomimic ``env_args`` or its ``robot_type`` is one robosuite robot (at the folder's
    ``fps``), else the embodiment its ``info`` and ``meta/stats.json`` describe (:func:`native_embodiment`)."""
    carried = carried_env_args(info, root)
    if carried is not None:
        return robot_descriptor(carried, source=str(root))
    robots = _robot_names(info)
    if robots is not None and len(robots) == 1 and robots[0] in ROBOSUITE_ROBOTS:
        return ROBOSUITE_ROBOTS[robots[0]].with_rate(float(info["fps"]))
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
