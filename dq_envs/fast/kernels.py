"""robosuite's OSC_POSE control law, compiled: one call runs a whole control step.

Numba compiles them (robosuite already depends on it and compiles its own control kernels with it):
the Python layers robosuite runs every substep cost more than the physics, while the
arithmetic itself is small. :func:`control_step` calls MuJoCo's C functions (``mj_step1``,
``mj_jacSite``, ``mj_fullM``, ``mj_step2``) through ctypes function pointers passed in, in the
order robosuite's step calls them. Each kernel performs robosuite 1.5's operations in robosuite's order:

* the reference data of ``Controller.update`` (site pose, site velocity as ``jacobian @ qvel``,
  the arm columns of the jacobians, the arm block of the mass matrix with robosuite's memory
  layout);
* the goal of ``OperationalSpaceController.set_goal`` for delta input in the base frame with the
  "achieved" update mode (``scale_action``, ``world_to_origin_frame``, ``goal_origin_to_eef_pose``);
* the torques of ``OperationalSpaceController.run_controller`` (uncoupled position/orientation),
  clipped to the actuator range as ``FixedBaseRobot.control`` does.

robosuite's own jitted functions (``opspace_matrices``, ``nullspace_torques``,
``orientation_error``, ``axisangle2quat``, ``quat2mat``) are called, not copied; ``np.dot`` inside
numba reaches the same BLAS routines numpy does, so every result is bit-equal to robosuite's
(``tests/dq_envs/test_fast_equality.py`` checks the states).
"""

from __future__ import annotations

import numba
import numpy as np
from robosuite.utils.control_utils import nullspace_torques, opspace_matrices, orientation_error

__all__ = ["reference", "scale", "goal", "torques", "write_ctrl", "control_step", "blas_agrees"]


@numba.njit(cache=True)
def reference(qpos, qvel, full_m, site_xpos, site_xmat, jacp, jacr, ref_id, qpos_idx, qvel_idx):
    """``Controller.update``: the reference site's pose, velocity, arm jacobians, joint state, mass matrix."""
    n = qvel_idx.shape[0]
    ref_pos = site_xpos[ref_id].copy()
    ref_ori = site_xmat[ref_id].reshape((3, 3)).copy()
    ref_pos_vel = np.dot(jacp, qvel)
    ref_ori_vel = np.dot(jacr, qvel)
    j_pos = np.empty((3, n))
    j_ori = np.empty((3, n))
    for j in range(n):
        for r in range(3):
            j_pos[r, j] = jacp[r, qvel_idx[j]]
            j_ori[r, j] = jacr[r, qvel_idx[j]]
    j_full = np.empty((6, n))
    j_full[:3] = j_pos
    j_full[3:] = j_ori
    joint_pos = qpos[qpos_idx]
    joint_vel = qvel[qvel_idx]
    # robosuite's ``mass_matrix[idx, :][:, idx]`` is Fortran-ordered; the same layout keeps the
    # same LAPACK/BLAS calls in opspace_matrices.
    mass = np.empty((n, n)).T
    for r in range(n):
        for c in range(n):
            mass[r, c] = full_m[qvel_idx[r], qvel_idx[c]]
    return ref_pos, ref_ori, ref_pos_vel, ref_ori_vel, j_pos, j_ori, j_full, joint_pos, joint_vel, mass


@numba.njit(cache=True)
def _pose(pos, rot):
    pose = np.zeros((4, 4))
    pose[:3, :3] = rot
    pose[:3, 3] = pos
    pose[3, 3] = 1.0
    return pose


@numba.njit(cache=True)
def _pose_inv(pose):
    inv = np.zeros((4, 4))
    inv[:3, :3] = pose[:3, :3].T
    inv[:3, 3] = -np.dot(np.ascontiguousarray(inv[:3, :3]), np.ascontiguousarray(pose[:3, 3]))
    inv[3, 3] = 1.0
    return inv


@numba.njit(cache=True)
def scale(delta, in_min, in_max, factor, in_mid, out_mid):
    """``Controller.scale_action``: clip to the input range, map onto the output range."""
    return (np.minimum(np.maximum(delta, in_min), in_max) - in_mid) * factor + out_mid


@numba.njit(cache=True)
def goal(delta_pos, rot_err, ref_pos, ref_ori, origin_pos, origin_ori):
    """``set_goal`` for delta input, base frame, "achieved" mode: the goal position and orientation.

    ``rot_err`` is robosuite's ``quat2mat(axisangle2quat(delta_rot))``, computed by the caller with
    robosuite's own functions (``axisangle2quat`` runs in numpy, whose ``cos``/``sin`` may differ
    from numba's in the last bit on some CPUs).
    """
    origin_inv = _pose_inv(_pose(origin_pos, origin_ori))
    world = np.eye(4)
    world[:3, 3] = ref_pos
    goal_pos = np.dot(origin_inv, world)[:3, 3] + delta_pos
    eef_in_origin = np.dot(origin_inv, _pose(ref_pos, ref_ori))
    goal_ori = np.dot(rot_err, np.ascontiguousarray(eef_in_origin[:3, :3]))
    return goal_pos, goal_ori


@numba.njit(cache=True)
def torques(qvel, qfrc_bias, qvel_idx, ref, jacp_base, jacr_base, origin_pos, origin_ori, goal_pos, goal_ori,
            kp, kd, initial_joint):
    """``run_controller``: the arm torques (before clipping) from reference data and goal."""
    ref_pos, ref_ori, ref_pos_vel, ref_ori_vel, j_pos, j_ori, j_full, joint_pos, joint_vel, mass = ref
    desired_pos = origin_pos + np.dot(origin_ori, goal_pos)
    desired_ori = np.dot(origin_ori, goal_ori)
    ori_error = orientation_error(desired_ori, ref_ori)
    position_error = desired_pos - ref_pos
    vel_pos_error = -(ref_pos_vel - np.dot(jacp_base, qvel))
    force = position_error * kp[0:3] + vel_pos_error * kd[0:3]
    vel_ori_error = -(ref_ori_vel - np.dot(jacr_base, qvel))
    torque = ori_error * kp[3:6] + vel_ori_error * kd[3:6]
    _, lambda_pos, lambda_ori, nullspace = opspace_matrices(mass, j_full, j_pos, j_ori)
    wrench = np.empty(6)
    wrench[:3] = np.dot(lambda_pos, force)
    wrench[3:] = np.dot(lambda_ori, torque)
    out = np.dot(j_full.T, wrench) + qfrc_bias[qvel_idx]
    out += nullspace_torques(mass, nullspace, initial_joint, joint_pos, joint_vel)
    return out


@numba.njit(cache=True)
def write_ctrl(ctrl, arm_torques, arm_act, arm_lo, arm_hi, grip_act, grip_ctrl):
    """``np.clip`` of the arm torques to the actuator range, then the gripper command, into ``data.ctrl``."""
    for j in range(arm_act.shape[0]):
        ctrl[arm_act[j]] = min(max(arm_torques[j], arm_lo[j]), arm_hi[j])
    for j in range(grip_act.shape[0]):
        ctrl[grip_act[j]] = grip_ctrl[j]


@numba.njit(cache=True)
def control_step(mj_step1, mj_step2, mj_jac_site, mj_full_m, m_ptr, d_ptr, n_sub, fresh, stale, qpos, qvel, qm,
                 qfrc_bias, site_xpos, site_xmat, ctrl, jacs, full_m, ids, qpos_idx, qvel_idx, arm_act, arm_lo,
                 arm_hi, grip_act, grip_ctrl, delta_pos, rot_err, kp, kd, initial_joint):
    """One control step: ``n_sub`` substeps of ``mj_step1``, controller, ``data.ctrl``, ``mj_step2``.

    ``mj_*`` are MuJoCo's C functions (ctypes), ``m_ptr`` / ``d_ptr`` the ``mjModel*`` / ``mjData*``.
    The goal is set on the first substep from the state after its ``mj_step1`` (``delta_pos``:
    the scaled position delta, ``rot_err``: the rotation of the scaled axis-angle delta). The
    reference data of the first substep is ``stale`` unless ``fresh`` (robosuite's controller
    recomputes it only when an update is due). ``jacs`` holds four (3, nv) arrays: the reference
    site's jacp, jacr, the base site's jacp, jacr. Returns the goal and the controller origin.
    """
    ref_id = ids[0]
    base_id = ids[1]
    jacp, jacr, jacp_base, jacr_base = jacs
    goal_pos = np.zeros(3)
    goal_ori = np.zeros((3, 3))
    origin_pos = np.zeros(3)
    origin_ori = np.zeros((3, 3))
    for i in range(n_sub):
        mj_step1(m_ptr, d_ptr)
        origin_pos = site_xpos[base_id].copy()
        origin_ori = site_xmat[base_id].reshape((3, 3)).copy()
        ref = stale
        if i > 0 or fresh:
            mj_jac_site(m_ptr, d_ptr, jacp.ctypes.data, jacr.ctypes.data, ref_id)
            mj_full_m(m_ptr, full_m.ctypes.data, qm.ctypes.data)
            ref = reference(qpos, qvel, full_m, site_xpos, site_xmat, jacp, jacr, ref_id, qpos_idx, qvel_idx)
        if i == 0:
            goal_pos, goal_ori = goal(delta_pos, rot_err, ref[0], ref[1], origin_pos, origin_ori)
        mj_jac_site(m_ptr, d_ptr, jacp_base.ctypes.data, jacr_base.ctypes.data, base_id)
        out = torques(qvel, qfrc_bias, qvel_idx, ref, jacp_base, jacr_base, origin_pos, origin_ori, goal_pos,
                      goal_ori, kp, kd, initial_joint)
        write_ctrl(ctrl, out, arm_act, arm_lo, arm_hi, grip_act, grip_ctrl)
        mj_step2(m_ptr, d_ptr)
    return goal_pos, goal_ori, origin_pos, origin_ori


@numba.njit(cache=True)
def dot_probe(a33, b3, b33, a44, b44, a3n, bn, j6n, w6):
    """The kernels' ``np.dot`` shapes and layouts, for comparison with numpy's (see ``blas_agrees``)."""
    return (np.dot(a33, b3), np.dot(a33, b33), np.dot(a44, b44), np.dot(a3n, bn), np.dot(j6n.T, w6))


def blas_agrees(nv: int, trials: int = 200) -> bool:
    """Whether numba's ``np.dot`` gives numpy's bits on this machine for every shape the kernels use.

    robosuite computes these products in numpy; the kernels compute them in numba, which calls
    scipy's BLAS where numpy calls its own. Both builds pick their kernels by CPU, so the check runs
    on the machine itself, on random inputs of several magnitudes.
    """
    rng = np.random.default_rng(0)
    for _ in range(trials):
        scale = 10.0 ** rng.integers(-3, 4)
        a33, b3, b33 = (rng.standard_normal(s) * scale for s in ((3, 3), (3,), (3, 3)))
        a44, b44 = rng.standard_normal((4, 4)) * scale, rng.standard_normal((4, 4))
        a3n, bn = rng.standard_normal((3, nv)) * scale, rng.standard_normal(nv)
        j6n, w6 = rng.standard_normal((6, 7)), rng.standard_normal(6) * scale
        got = dot_probe(a33, b3, b33, a44, b44, a3n, bn, j6n, w6)
        want = (np.dot(a33, b3), np.dot(a33, b33), np.dot(a44, b44), np.dot(a3n, bn), np.dot(j6n.T, w6))
        if not all(np.array_equal(g, w) for g, w in zip(got, want)):
            return False
    return True
