"""The fast control step: robosuite's ``step`` for a Panda on OSC_POSE, without its Python layers.

:class:`FastStepper` runs, for one action, what ``MujocoEnv.step`` runs with ``lite_physics``:
per substep ``mj_step1``, the controller (robosuite's composite ``BASIC`` controller: the arm's
OSC_POSE and the gripper's ``GRIP``), the clipped torques into ``data.ctrl``, ``mj_step2``; then
``timestep`` and ``cur_time``. The MuJoCo calls are the same, in the same order, and the controller
arithmetic is robosuite's (:mod:`dq_envs.fast.kernels`), so states are bit-equal to robosuite's.

What it leaves out, because nothing the suite computes reads it: robosuite's per-substep
observable sampling (the env computes fresh observations itself after the step), and the robot's
proprioceptive history buffers (``recent_qpos``, ``recent_ee_pose``, ... that feed robosuite's
``js_energy`` / ``ee_ft_integral`` helpers). The controller objects are kept in step: goal, gripper
command and ``new_update`` are written back, so robosuite's own ``step`` may follow at any time.

:func:`unsupported_reason` says why an env cannot use it (``None`` when it can).
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np
from robosuite.utils.transform_utils import axisangle2quat, quat2mat

from dq_envs.fast import kernels

__all__ = ["FastStepper", "unsupported_reason", "SUPPORTED_ROBOSUITE"]

# MuJoCo's C functions (the module ``mujoco`` re-exports them; its type stubs do not declare them).
_mj: Any = importlib.import_module("mujoco._functions")

# The robosuite releases whose step, controllers and observables the fast path was checked against.
SUPPORTED_ROBOSUITE: tuple[str, ...] = ("1.5.2",)


def unsupported_reason(rs: Any) -> str | None:
    """Why robosuite env ``rs`` cannot step through :class:`FastStepper`; ``None`` if it can."""
    import robosuite
    import robosuite.macros as macros
    from robosuite.controllers.composite.composite_controller import CompositeController
    from robosuite.controllers.parts.arm.osc import OperationalSpaceController
    from robosuite.controllers.parts.gripper.simple_grip import SimpleGripController
    from robosuite.environments.base import MujocoEnv
    from robosuite.environments.robot_env import RobotEnv
    from robosuite.models.grippers.panda_gripper import PandaGripper
    from robosuite.robots.fixed_base_robot import FixedBaseRobot

    if robosuite.__version__ not in SUPPORTED_ROBOSUITE:
        return f"robosuite {robosuite.__version__} (checked: {', '.join(SUPPORTED_ROBOSUITE)})"
    if not macros.ENABLE_NUMBA:
        return "robosuite's numba kernels are disabled (macros.ENABLE_NUMBA)"
    env_type = type(rs)
    if env_type.step is not MujocoEnv.step or env_type._pre_action is not RobotEnv._pre_action:
        return f"{env_type.__name__} overrides step or _pre_action"
    if not rs.lite_physics:
        return "lite_physics=False"
    if not rs.ignore_done:
        return "ignore_done=False"
    if rs.viewer is not None or rs.has_renderer:
        return "an on-screen renderer"
    ratio = rs.control_timestep / rs.model_timestep
    if abs(ratio - round(ratio)) > 1e-9:
        return f"control timestep {rs.control_timestep} is not a whole number of substeps"
    if len(rs.robots) != 1:
        return f"{len(rs.robots)} robots"
    robot = rs.robots[0]
    if type(robot) is not FixedBaseRobot or type(robot.robot_model).__name__ != "Panda":
        return f"robot {type(robot.robot_model).__name__} ({type(robot).__name__}); supported: Panda"
    comp = robot.composite_controller
    if type(comp) is not CompositeController:
        return f"composite controller {type(comp).__name__}; supported: BASIC"
    if list(comp.part_controllers) != ["right", "right_gripper"]:
        return f"controller parts {list(comp.part_controllers)}; supported: right, right_gripper"
    osc, grip = comp.part_controllers["right"], comp.part_controllers["right_gripper"]
    if type(osc) is not OperationalSpaceController:
        return f"arm controller {type(osc).__name__}; supported: OSC_POSE"
    osc_config = {
        "impedance_mode": (osc.impedance_mode, "fixed"),
        "input_type": (osc.input_type, "delta"),
        "input_ref_frame": (osc.input_ref_frame, "base"),
        "uncouple_pos_ori": (osc.uncoupling, True),
        "control_ori": (osc.use_ori, True),
        "goal update mode": (getattr(osc, "_goal_update_mode", None), "achieved"),
        "interpolation": (osc.interpolator_pos is None and osc.interpolator_ori is None, True),
        "position_limits": (osc.position_limits is None, True),
        "orientation_limits": (osc.orientation_limits is None, True),
        "ref site": (osc.num_ref_sites, 1),
    }
    for name, (value, wanted) in osc_config.items():
        if value != wanted:
            return f"OSC_POSE {name} {value!r} (supported: {wanted!r})"
    if type(grip) is not SimpleGripController or grip.interpolator is not None or not grip.use_action_scaling:
        return f"gripper controller {type(grip).__name__} with interpolation or without action scaling"
    gripper = robot.gripper.get("right")
    if type(gripper) is not PandaGripper:
        return f"gripper {type(gripper).__name__}; supported: PandaGripper"
    return None


class FastStepper:
    """Steps robosuite env ``rs`` (one :func:`unsupported_reason` accepts) with robosuite's dynamics.

    Example:
        >>> import numpy as np, robosuite
        >>> from dq_envs.config import TASKS
        >>> from dq_envs.robosuite_env import robosuite_kwargs
        >>> rs = robosuite.make(**robosuite_kwargs(TASKS["Lift"]))
        >>> _ = rs.reset()
        >>> FastStepper(rs).step(np.zeros(7))
        >>> rs.timestep
        1
    """

    def __init__(self, rs: Any) -> None:
        reason = unsupported_reason(rs)
        if reason is not None:
            raise ValueError(f"fast stepping does not support this env: {reason}")
        self._rs = rs
        self._bind()

    def _bind(self) -> None:
        # MuJoCo arrays are views into mjData: valid until robosuite builds a new simulation.
        rs = self._rs
        sim = rs.sim
        self._sim = sim
        self._m, self._d = sim.model._model, sim.data._data
        m, d = self._m, self._d
        robot = rs.robots[0]
        osc = robot.composite_controller.part_controllers["right"]
        self._n_sub = int(round(rs.control_timestep / rs.model_timestep))
        base_site = sim.model.site_name2id(f"{osc.naming_prefix}{osc.part_name}_center")
        self._ref_site = int(sim.model.site_name2id(osc.ref_name))
        self._base_site = int(base_site)
        self._ids = np.array([self._ref_site, self._base_site], dtype=np.int64)
        self._qpos_idx = np.asarray(osc.qpos_index, dtype=np.int64)
        self._qvel_idx = np.asarray(osc.qvel_index, dtype=np.int64)
        self._views = (d.qpos, d.qvel, d.qfrc_bias, d.site_xpos, d.site_xmat, d.ctrl)
        self._qM = d.qM
        self._jac = np.zeros((12, m.nv))
        self._full_m = np.zeros((m.nv, m.nv))
        acts = robot._ref_actuators_indexes_dict
        ctrl_range = sim.model.actuator_ctrlrange
        arm, grip = np.asarray(acts["right"], dtype=np.int64), np.asarray(acts["right_gripper"], dtype=np.int64)
        self._arm = (arm, ctrl_range[arm, 0].copy(), ctrl_range[arm, 1].copy())
        self._grip_act, self._grip_range = grip, (ctrl_range[grip, 0].copy(), ctrl_range[grip, 1].copy())
        # scale_action's constants, computed as robosuite computes them on first use.
        self._scaling = (
            osc.input_min,
            osc.input_max,
            abs(osc.output_max - osc.output_min) / abs(osc.input_max - osc.input_min),
            (osc.input_max + osc.input_min) / 2.0,
            (osc.output_max + osc.output_min) / 2.0,
        )

    def step(self, action: np.ndarray) -> None:
        """One control step of ``action`` (robosuite's action layout: 6 arm deltas, 1 gripper)."""
        rs = self._rs
        if rs.sim is not self._sim:
            self._bind()
        if rs.done:
            raise ValueError("executing action in terminated episode")
        rs.timestep += 1
        m, d = self._m, self._d
        qpos, qvel, qfrc_bias, site_xpos, site_xmat, ctrl = self._views
        jac, full_m, ids = self._jac, self._full_m, self._ids
        arm_act, arm_lo, arm_hi = self._arm
        robot = rs.robots[0]
        comp = robot.composite_controller  # robosuite builds new controllers on every reset
        osc, grip = comp.part_controllers["right"], comp.part_controllers["right_gripper"]
        step1, step2, jac_site, full = _mj.mj_step1, _mj.mj_step2, _mj.mj_jacSite, _mj.mj_fullM

        # Policy substep: the goal is set from the state after mj_step1, as robosuite sets it.
        step1(m, d)
        origin_pos = np.array(site_xpos[self._base_site])
        origin_ori = np.array(site_xmat[self._base_site].reshape([3, 3]))
        if osc.new_update:
            jac_site(m, d, jac[0:3], jac[3:6], self._ref_site)
            full(m, full_m, self._qM)
            ref = kernels.reference(qpos, qvel, full_m, site_xpos, site_xmat, jac[0:3], jac[3:6], self._ref_site,
                                    self._qpos_idx, self._qvel_idx)
        else:
            # Right after a reset robosuite's controller still holds the reference data of the
            # reset state (update() waits for new_update); so does this step.
            ref = (osc.ref_pos, osc.ref_ori_mat, osc.ref_pos_vel, osc.ref_ori_vel, osc.J_pos, osc.J_ori,
                   osc.J_full, osc.joint_pos, osc.joint_vel, osc.mass_matrix)
        delta = kernels.scale(np.ascontiguousarray(action[0:6]), *self._scaling)
        rot_err = quat2mat(axisangle2quat(delta[3:6]))
        goal_pos, goal_ori = kernels.goal(np.ascontiguousarray(delta[0:3]), rot_err, ref[0], ref[1], origin_pos,
                                          origin_ori)
        gripper = robot.gripper["right"]
        grip.set_goal(gripper.format_action(action[6:7]))
        grip_ctrl = np.clip(grip.run_controller(), *self._grip_range)
        kp, kd, initial = osc.kp, osc.kd, osc.initial_joint
        jac_site(m, d, jac[6:9], jac[9:12], self._base_site)
        out = kernels.torques(qvel, qfrc_bias, self._qvel_idx, ref, jac[6:9], jac[9:12], origin_pos, origin_ori,
                              goal_pos, goal_ori, kp, kd, initial)
        kernels.write_ctrl(ctrl, out, arm_act, arm_lo, arm_hi, self._grip_act, grip_ctrl)
        step2(m, d)

        qpos_idx, qvel_idx, grip_act, substep = self._qpos_idx, self._qvel_idx, self._grip_act, kernels.substep
        ref_site, base_site, qm = self._ref_site, self._base_site, self._qM
        for _ in range(self._n_sub - 1):
            step1(m, d)
            jac_site(m, d, jac[0:3], jac[3:6], ref_site)
            jac_site(m, d, jac[6:9], jac[9:12], base_site)
            full(m, full_m, qm)
            substep(qpos, qvel, full_m, qfrc_bias, site_xpos, site_xmat, ctrl, jac, ids, qpos_idx, qvel_idx,
                    arm_act, arm_lo, arm_hi, grip_act, grip_ctrl, goal_pos, goal_ori, kp, kd, initial)
            step2(m, d)

        # Leave robosuite's controller as its own step would: the goal set, an update due.
        osc.goal_pos, osc.goal_ori = goal_pos, goal_ori
        osc.origin_pos, osc.origin_ori = origin_pos, origin_ori
        osc.new_update = True
        rs.cur_time += rs.control_timestep
