"""The suite's tasks, in one table: what DQ knows of each robomimic task on robosuite.

Two layers read :data:`SUITE_TASKS` and neither keeps a copy of its numbers: the env suite
(:mod:`dq_envs.config`: the robosuite class ``gym.make`` builds, the registered horizon, the robot
and control rate it records with) and the dataset layer (:mod:`dq_datasets.tasks`: the ``object``
observation's columns, the object's start placement, the task's workspace, the robot's base, to
read a file's arrays right). It lives here, below both (the dataset layer never imports
``dq_envs``), beside the robot facts it refers to (:mod:`dq_embodiment.robomimic`).

``object`` layouts (robosuite ``object-state``, checked in robosuite 1.5.2's task sources):

* robosuite >= 1.5, NutAssemblySquare / PickPlaceCan: ``[obj_to_eef_pos 3, obj_to_eef_quat 4,
  obj_pos 3, obj_quat 4]``; robosuite < 1.5 (robomimic's downloads) put ``obj_pos`` and
  ``obj_quat`` first (:attr:`SuiteTask.legacy_object_layout`).
* Lift (every version): ``[cube_pos 3, cube_quat 4, gripper_to_cube_pos 3]``.

>>> sq = SUITE_TASKS["Square"]
>>> sq.robosuite_env, sq.default_horizon, sq.control_freq, sq.object_dim
('NutAssemblySquare', 400, 20, 14)
>>> sq.layout(new=False)[0]
('object_pos', 0, 3)
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Box", "ObjectLayout", "SuiteTask", "SUITE_TASKS"]

Box = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
ObjectLayout = tuple[tuple[str, int, int], ...]
"""``(field, start, stop)`` triples naming the columns of ``obs["object"]``."""


@dataclass(frozen=True)
class SuiteTask:
    """One task of the suite (all positions in robosuite's world frame, metres).

    Attributes:
        name: the suite name (``DQ/<name>-v0``).
        robosuite_env: the robosuite environment class name (robomimic's ``env_args["env_name"]``).
        default_horizon: ``max_episode_steps`` registered by default (robomimic's PH rollout horizon).
        robot: robosuite robot name the task is recorded with.
        control_freq: Hz; the dataset fps (an int: it goes into robosuite's ``env_kwargs`` as is).
        object_layout: columns of ``obs["object"]`` in robosuite >= 1.5; ``object_pos`` is the
            manipulated object's position.
        legacy_object_layout: the same in robosuite < 1.5 (``()``: as :attr:`object_layout`).
        placement_x, placement_y: range the object's start position is sampled from (``None``
            where robosuite samples it relative to a moving reference).
        workspace: ``((xlo, xhi), (ylo, yhi), (zlo, zhi))`` box the task's motion spans, or
            ``None`` where DQ has not measured one.
        robot_base: world position of robot 0's base, or ``None`` where unknown.
        target_xy: world xy where the object must end up, or ``None`` where the goal is not one
            fixed point.
    """

    name: str
    robosuite_env: str
    default_horizon: int = 400
    robot: str = "Panda"
    control_freq: int = 20
    object_layout: ObjectLayout = ()
    legacy_object_layout: ObjectLayout = ()
    placement_x: tuple[float, float] | None = None
    placement_y: tuple[float, float] | None = None
    workspace: Box | None = None
    robot_base: tuple[float, float, float] | None = None
    target_xy: tuple[float, float] | None = None

    @property
    def object_dim(self) -> int:
        """Width of ``obs["object"]``."""
        return max((stop for _, _, stop in self.object_layout), default=0)

    def layout(self, new: bool) -> ObjectLayout:
        """The ``object`` columns in robosuite >= 1.5 (``new``) or before it."""
        return self.object_layout if new or not self.legacy_object_layout else self.legacy_object_layout


_NEW: ObjectLayout = (("object_to_eef_pos", 0, 3), ("object_to_eef_quat", 3, 7), ("object_pos", 7, 10), ("object_quat", 10, 14))
_OLD: ObjectLayout = (("object_pos", 0, 3), ("object_quat", 3, 7), ("object_to_eef_pos", 7, 10), ("object_to_eef_quat", 10, 14))
_LIFT: ObjectLayout = (("object_pos", 0, 3), ("object_quat", 3, 7), ("gripper_to_object_pos", 7, 10))

# The Square workspace as an axis-aligned box in the world frame, metres, rows x, y, z:
# [low, high]. It bounds where the grip site must go to solve the task (robosuite 1.5.2
# NutAssemblySquare, measured on the suite's env): the start pose (-0.09, -0.01, 1.02); the nut
# placement range widened by the grasp radius along the handle (0.0615, any yaw) plus 3 cm
# approach margin; the square peg at (0.23, 0.10) widened the same way; z from the table top
# (0.82) to above the carry height (about 1.0, the nut clears the peg top at 0.95) plus margin.
_SQUARE_BOX: Box = ((-0.21, 0.32), (-0.05, 0.32), (0.82, 1.10))

# robot0's base in robosuite 1.5.2's arenas: the table arena (Lift, NutAssembly) and the bins arena.
_TABLE_BASE = (-0.56, 0.0, 0.912)
_BINS_BASE = (-0.5, -0.1, 0.912)

# Placement ranges from robosuite 1.5.2's samplers: NutAssembly square nut x [-0.115, -0.11],
# y [0.11, 0.225]; Lift cube x, y [-0.03, 0.03]; PickPlaceCan samples in bin 1 relative to its
# (fixed) centre: x [-0.045, 0.245], y [-0.445, -0.055].
SUITE_TASKS: dict[str, SuiteTask] = {
    "Square": SuiteTask("Square", "NutAssemblySquare", object_layout=_NEW, legacy_object_layout=_OLD,
                        placement_x=(-0.115, -0.11), placement_y=(0.11, 0.225), workspace=_SQUARE_BOX,
                        robot_base=_TABLE_BASE, target_xy=(0.23, 0.10)),
    "Lift": SuiteTask("Lift", "Lift", object_layout=_LIFT, placement_x=(-0.03, 0.03), placement_y=(-0.03, 0.03),
                      robot_base=_TABLE_BASE),
    "Can": SuiteTask("Can", "PickPlaceCan", object_layout=_NEW, legacy_object_layout=_OLD,
                     placement_x=(-0.045, 0.245), placement_y=(-0.445, -0.055), robot_base=_BINS_BASE),
}
