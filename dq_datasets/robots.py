"""The embodiment of a robomimic file: which robot ``/data@env_args`` names, as a
:class:`~dq_embodiment.schema.Embodiment` (every robot fact lives in :mod:`dq_embodiment`).

A robomimic file names its robot in ``env_args["env_kwargs"]["robots"]`` (robosuite's robot
class, e.g. ``["Panda"]``); a file without a robot name takes its task's robot
(:attr:`TaskDescriptor.robot`, the robot robomimic and DQ record that task with). A robot DQ ships
no descriptor of raises :class:`UnknownRobotError` instead of being checked against another
robot's limits. Which observation key holds what is the embodiment's to say
(:meth:`~dq_embodiment.schema.Embodiment.obs_field` of a :class:`~dq_embodiment.schema.Role`);
this module exports no key.

>>> r = robot_descriptor({"env_name": "Lift", "env_version": "1.5.2", "env_kwargs": {"robots": ["Panda"]}})
>>> r.name, r.action_dim, r.joint_limits.shape, r.rate_hz
('Panda', 7, (7, 2), 20.0)
>>> sorted(r.proprio_ranges(base=(-0.56, 0.0, 0.912)))
['robot0_eef_pos', 'robot0_gripper_qpos', 'robot0_joint_pos']
"""

from __future__ import annotations

from typing import Any

from dq_datasets.schema import DatasetError
from dq_datasets.tasks import KNOWN_TASKS, declared_control_freq
from dq_embodiment.robomimic import ROBOSUITE_ROBOTS
from dq_embodiment.schema import Embodiment
from dq_errors import NotFound

__all__ = ["UnknownRobotError", "robot_descriptor", "robot_or_none"]


class UnknownRobotError(DatasetError, NotFound):
    """The file's robot is not known to DQ (its limits and action layout cannot be checked)."""


def _task_robot(env_name: Any) -> str | None:
    for (name, _new), desc in KNOWN_TASKS.items():
        if name == env_name:
            return desc.robot
    return None


def robot_descriptor(env_args: dict[str, Any] | None, *, source: str = "dataset") -> Embodiment:
    """The :class:`~dq_embodiment.schema.Embodiment` of a file with robomimic ``env_args``
    (``source`` names it in errors), at the file's ``control_freq`` when it declares one.

    The robot is ``env_kwargs["robots"]`` (one name or a one-element list), else the robot of the
    file's task. Raises :class:`UnknownRobotError` for several robots, a robot DQ does not know,
    or no robot name and no known task.
    """
    args = env_args if isinstance(env_args, dict) else {}
    kwargs = args.get("env_kwargs")
    robots = kwargs.get("robots") if isinstance(kwargs, dict) else None
    if robots is None:
        name = _task_robot(args.get("env_name"))
        if name is None:
            raise UnknownRobotError(f"{source}: env_args name no robot and no task DQ knows, so the robot is unknown")
    else:
        names = [robots] if isinstance(robots, str) else list(robots) if isinstance(robots, (list, tuple)) else None
        if not names or len(names) != 1 or not isinstance(names[0], str):
            raise UnknownRobotError(f"{source}: env_kwargs robots {robots!r}: DQ knows single-robot files only")
        name = names[0]
    if name not in ROBOSUITE_ROBOTS:
        raise UnknownRobotError(f"{source}: robot {name!r} is not one DQ knows ({sorted(ROBOSUITE_ROBOTS)})")
    try:
        freq = declared_control_freq(args, source=source)
    except DatasetError:
        freq = None  # the task descriptor reports a bad control_freq; the robot's facts do not depend on it
    return ROBOSUITE_ROBOTS[name] if freq is None else ROBOSUITE_ROBOTS[name].with_rate(freq)


def robot_or_none(reader: Any) -> Embodiment | None:
    """``reader.robot`` (any reader of the reader protocol), or ``None`` where its robot is unknown."""
    try:
        return reader.robot
    except UnknownRobotError:
        return None
