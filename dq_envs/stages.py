"""The 0-4 partial-credit rubric (the quality-metrics article, "Task Success Rate": 0 complete failure, 1 task
started, 2 key intermediate achieved, 3 near-complete, 4 full success), computed from the
current simulator state of a robosuite env.

Each function returns the highest stage whose condition holds *now*; an episode's score is the
maximum over its steps (a dataset keeps demos scoring 3-4). Thresholds are in metres, world frame.
Rest heights were measured after the objects settle: square nut centre z = 0.830, Lift cube
z = 0.820, can z = 0.860.

Square (``NutAssemblySquare``):
    * 4 - robosuite ``_check_success()``: nut xy within 3 cm of the square peg (per axis), nut
      z < 0.87 (table 0.82 + 0.05), grip site farther than about 4.2 cm from the nut centre.
    * 3 - nut centre within 3 cm of the peg in x and y and nut z < 1.02 (aligned over the peg,
      low enough to be lowered onto it, or on the peg but still held).
    * 2 - both fingers touch the nut (robosuite ``_check_grasp``) and nut z > 0.85 (lifted 2 cm).
    * 1 - grip site within 3 cm of the handle site, or the nut is grasped. (Not "nut z > 0.85"
      alone: the nut spawns at z 0.89 and falls to the table during the first steps.)
    * 0 - otherwise.

Lift (``Lift``):
    * 4 - ``_check_success()``: cube z > table + 0.04 (0.84).
    * 3 - cube grasped and cube z > 0.83 (lifted 1 cm).
    * 2 - cube grasped (both fingers in contact).
    * 1 - grip site within 3 cm of the cube centre.

Can (``PickPlaceCan``):
    * 4 - ``_check_success()``: can inside its target bin region, gripper released.
    * 3 - can xy inside the target bin's quarter (robosuite's bin test, any height).
    * 2 - can grasped and can z > 0.88 (lifted 2 cm).
    * 1 - grip site within 3 cm of the can centre, or the can is grasped.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

__all__ = ["task_stage", "STAGE_FUNCTIONS"]

NEAR = 0.03  # m: "the gripper has reached the object"
SQUARE_LIFTED_Z = 0.85
SQUARE_OVER_PEG_XY = 0.03
SQUARE_OVER_PEG_Z = 1.02
LIFT_LIFTED_Z = 0.83
CAN_LIFTED_Z = 0.88


def _grip_site(env: Any) -> np.ndarray:
    robot = env.robots[0]
    return env.sim.data.site_xpos[robot.eef_site_id["right"]]


GRASP_REACH = 0.08  # m: beyond this the fingers cannot touch the object; skip the contact scan


def _grasped(env: Any, geoms: Any, distance: float) -> bool:
    # robosuite's contact scan is a Python loop over all contacts: only run it when it can be true
    if distance > GRASP_REACH:
        return False
    return bool(env._check_grasp(gripper=env.robots[0].gripper, object_geoms=geoms))


def square_stage(env: Any, success: bool) -> int:
    if success:
        return 4
    nut = env.nuts[env.nut_id]
    nut_pos = env.sim.data.body_xpos[env.obj_body_id[nut.name]]
    peg_pos = env.sim.data.body_xpos[env.peg1_body_id]
    if np.all(np.abs(nut_pos[:2] - peg_pos[:2]) < SQUARE_OVER_PEG_XY) and nut_pos[2] < SQUARE_OVER_PEG_Z:
        return 3
    handle = env.sim.data.site_xpos[env.sim.model.site_name2id(nut.important_sites["handle"])]
    to_handle = float(np.linalg.norm(_grip_site(env) - handle))
    grasped = _grasped(env, nut.contact_geoms, to_handle)
    if grasped and nut_pos[2] > SQUARE_LIFTED_Z:
        return 2
    if grasped or to_handle < NEAR:
        return 1
    return 0


def lift_stage(env: Any, success: bool) -> int:
    if success:
        return 4
    cube_pos = env.sim.data.body_xpos[env.cube_body_id]
    to_cube = float(np.linalg.norm(_grip_site(env) - cube_pos))
    grasped = _grasped(env, env.cube, to_cube)
    if grasped and cube_pos[2] > LIFT_LIFTED_Z:
        return 3
    if grasped:
        return 2
    if to_cube < NEAR:
        return 1
    return 0


def can_stage(env: Any, success: bool) -> int:
    if success:
        return 4
    obj = env.objects[env.object_id]
    can_pos = env.sim.data.body_xpos[env.obj_body_id[obj.name]]
    lo, hi = _bin_quarter(env, env.object_id)
    if np.all(can_pos[:2] > lo) and np.all(can_pos[:2] < hi):
        return 3
    to_can = float(np.linalg.norm(_grip_site(env) - can_pos))
    grasped = _grasped(env, obj, to_can)
    if grasped and can_pos[2] > CAN_LIFTED_Z:
        return 2
    if grasped or to_can < NEAR:
        return 1
    return 0


def _bin_quarter(env: Any, bin_id: int) -> tuple[np.ndarray, np.ndarray]:
    # The xy box of robosuite's ``PickPlace.not_in_bin`` for this object's target quarter.
    low = np.array(env.bin2_pos[:2], dtype=float)
    if bin_id in (0, 2):
        low[0] -= env.bin_size[0] / 2
    if bin_id < 2:
        low[1] -= env.bin_size[1] / 2
    return low, low + np.asarray(env.bin_size[:2]) / 2


STAGE_FUNCTIONS: dict[str, Callable[[Any, bool], int]] = {
    "NutAssemblySquare": square_stage,
    "Lift": lift_stage,
    "PickPlaceCan": can_stage,
}


def task_stage(env: Any, success: bool | None = None) -> int:
    """The rubric stage (0-4) of a robosuite env's current state; see the module docstring.

    ``success``: ``env._check_success()`` when the caller already has it (it is stage 4).
    """
    stage = STAGE_FUNCTIONS[type(env).__name__]
    return stage(env, bool(env._check_success()) if success is None else success)
