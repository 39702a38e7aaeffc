"""Robot descriptors: what the metrics and gates must know about the robot a file was recorded on.

A robomimic file names its robot in ``/data@env_args["env_kwargs"]["robots"]`` (robosuite's
robot class, e.g. ``["Panda"]``); it does not say the robot's joint limits, rated joint speeds,
the physical range of each proprioceptive reading or the layout of its actions.
:func:`robot_descriptor` looks the robot up in :data:`KNOWN_ROBOTS`, a small table kept here (the
dataset layer never imports ``dq_envs``; a test checks these numbers against the simulator's
robot model). A file without a robot name takes its task's robot (:attr:`TaskDescriptor.robot`,
the robot robomimic and DQ record that task with); a robot not in the table raises
:class:`UnknownRobotError` instead of being checked against another robot's limits.

The observation keys are robosuite's names for robot 0 (:data:`EEF_POS` etc.).

>>> r = robot_descriptor({"env_name": "Lift", "env_version": "1.5.2", "env_kwargs": {"robots": ["Panda"]}})
>>> r.name, r.action_dim, r.joint_limits.shape
('Panda', 7, (7, 2))
>>> sorted(r.proprio_ranges(base=(-0.56, 0.0, 0.912)))
['robot0_eef_pos', 'robot0_gripper_qpos', 'robot0_joint_pos']
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dq_datasets.schema import DatasetError
from dq_datasets.tasks import KNOWN_TASKS, Box
from dq_errors import NotFound

__all__ = [
    "ActionField",
    "EEF_POS",
    "EEF_QUAT",
    "GRIPPER_QPOS",
    "JOINT_POS",
    "JOINT_VEL",
    "KNOWN_ROBOTS",
    "RobotDescriptor",
    "UnknownRobotError",
    "robot_descriptor",
]

# robosuite's observation keys of robot 0 (single-arm robots).
EEF_POS = "robot0_eef_pos"
EEF_QUAT = "robot0_eef_quat"
GRIPPER_QPOS = "robot0_gripper_qpos"
JOINT_POS = "robot0_joint_pos"
JOINT_VEL = "robot0_joint_vel"


class UnknownRobotError(DatasetError, NotFound):
    """The file's robot is not known to DQ (its limits and action layout cannot be checked)."""


ActionField = tuple[str, int, int]


@dataclass(frozen=True)
class RobotDescriptor:
    """Per-robot facts (SI units, joints in the robot model's order).

    Attributes:
        name: robosuite robot class (``env_kwargs["robots"][0]``).
        joint_limits: ``(n_joints, 2)`` position limits, rad.
        joint_vel_limits: ``(n_joints,)`` rated joint speeds, rad/s.
        gripper_qpos_range: ``(n_fingers, 2)`` finger joint ranges (m), the columns of
            ``robot0_gripper_qpos``.
        reach_box: ``((xlo, xhi), (ylo, yhi), (zlo, zhi))`` about the robot's base that the end
            effector cannot leave (m).
        action_layout: ``(field, start, stop)`` triples of one action (robosuite's OSC_POSE
            controller plus the gripper command, as robomimic stores them).
        action_dim: width of one action.
    """

    name: str
    joint_limits: np.ndarray = field(compare=False)
    joint_vel_limits: np.ndarray = field(compare=False)
    gripper_qpos_range: np.ndarray = field(compare=False)
    reach_box: Box
    action_layout: tuple[ActionField, ...]
    action_dim: int

    @property
    def n_joints(self) -> int:
        return int(self.joint_limits.shape[0])

    @property
    def required_obs(self) -> tuple[str, ...]:
        """The proprioceptive keys every episode of this robot must carry (the kinematic metrics read them)."""
        return (EEF_POS, JOINT_POS, JOINT_VEL)

    @property
    def frozen_obs(self) -> tuple[str, ...]:
        """Sensors whose exact repeats over several steps mean a frozen reading."""
        return (JOINT_POS, EEF_POS)

    @property
    def unit_quat_obs(self) -> tuple[str, ...]:
        """Keys holding an orientation quaternion (unit norm)."""
        return (EEF_QUAT,)

    def proprio_ranges(self, base: tuple[float, float, float] | None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``key -> (low, high)`` per column of every proprioceptive key with a physical range:
        joint positions (the joint limits), gripper fingers (the finger joint ranges) and, with the
        task's robot ``base`` position (world frame), the end effector's position (the reach box
        about the base)."""
        out = {
            JOINT_POS: (self.joint_limits[:, 0], self.joint_limits[:, 1]),
            GRIPPER_QPOS: (self.gripper_qpos_range[:, 0], self.gripper_qpos_range[:, 1]),
        }
        if base is not None:
            box = np.asarray(self.reach_box, dtype=np.float64)
            b = np.asarray(base, dtype=np.float64)
            out[EEF_POS] = (b + box[:, 0], b + box[:, 1])
        return out


_OSC_POSE: tuple[ActionField, ...] = (("delta_pos", 0, 3), ("delta_rot", 3, 6), ("gripper", 6, 7))

# Franka Emika Panda (Franka datasheet; robosuite 1.5.2's models/assets/robots/panda/robot.xml and
# grippers/panda_gripper.xml): joint position limits, rated joint speeds (FCI "Robot and interface
# specifications": 2.175 rad/s for joints 1-4, 2.61 for 5-7), finger joint ranges. The reach box:
# the datasheet's 0.855 m reach from the shoulder (0.333 m above the base) plus the hand to the
# grip site, rounded up to 1.0 m.
_PANDA = RobotDescriptor(
    name="Panda",
    joint_limits=np.array([
        [-2.8973, 2.8973], [-1.7628, 1.7628], [-2.8973, 2.8973], [-3.0718, -0.0698],
        [-2.8973, 2.8973], [-0.0175, 3.7525], [-2.8973, 2.8973],
    ]),
    joint_vel_limits=np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
    gripper_qpos_range=np.array([[0.0, 0.04], [-0.04, 0.0]]),
    reach_box=((-1.0, 1.0), (-1.0, 1.0), (0.333 - 1.0, 0.333 + 1.0)),
    action_layout=_OSC_POSE,
    action_dim=7,
)
for _a in (_PANDA.joint_limits, _PANDA.joint_vel_limits, _PANDA.gripper_qpos_range):
    _a.setflags(write=False)

KNOWN_ROBOTS: dict[str, RobotDescriptor] = {"Panda": _PANDA}


def _task_robot(env_name: Any) -> str | None:
    for (name, _new), desc in KNOWN_TASKS.items():
        if name == env_name:
            return desc.robot
    return None


def robot_descriptor(env_args: dict[str, Any] | None, *, source: str = "dataset") -> RobotDescriptor:
    """The :class:`RobotDescriptor` of a file with robomimic ``env_args`` (``source`` names it in errors).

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
    if name not in KNOWN_ROBOTS:
        raise UnknownRobotError(f"{source}: robot {name!r} is not one DQ knows ({sorted(KNOWN_ROBOTS)})")
    return KNOWN_ROBOTS[name]
