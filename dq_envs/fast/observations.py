"""Observations of the current simulator state, without robosuite's observable machinery.

robosuite refreshes every observable through its ``Observable`` objects (sampling timers, corrupters,
filters, delayers, caches) and the suite's env refreshed them twice per step, because the
object-to-eef terms of ``object-state`` read other observables from robosuite's cache. Here:

* the robot's proprioceptive keys are read straight from ``mjData`` with the sensors' own
  formulas (index copies, ``np.cos``/``np.sin``, robosuite's ``mat2quat``); all of them, since
  the object sensors read some of them from the cache;
* ``object`` (robosuite's ``object-state``), only when asked for, runs the task's own object sensors - the enabled
  observables of modality ``object``, in robosuite's order - twice over a cache that already holds
  the fresh robot keys, as robosuite's two forced refreshes do, and concatenates the active ones.

The result equals ``_update_observables(force=True)`` twice followed by ``_get_observations()``,
bit for bit, as long as the observables have no corrupter, filter or delayer (checked:
:func:`unsupported_reason`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["FastObservations", "unsupported_reason", "ROBOT_KEYS"]

# robosuite's robot observables (prefix "robot0_") computed here directly.
ROBOT_KEYS: tuple[str, ...] = (
    "joint_pos",
    "joint_pos_cos",
    "joint_pos_sin",
    "joint_vel",
    "joint_acc",
    "eef_pos",
    "eef_quat",
    "eef_quat_site",
    "gripper_qpos",
    "gripper_qvel",
)


def unsupported_reason(rs: Any) -> str | None:
    """Why ``rs``'s observations cannot be computed here; ``None`` if they can."""
    from robosuite.utils.observables import NO_CORRUPTION, NO_DELAY, NO_FILTER

    if len(rs.robots) != 1 or len(rs.robots[0].arms) != 1:
        return "not a single one-arm robot"
    for name, obs in rs._observables.items():
        if not obs.is_enabled():
            continue
        if obs._corrupter is not NO_CORRUPTION or obs._filter is not NO_FILTER or obs._delayer is not NO_DELAY:
            return f"observable {name} has a corrupter, filter or delayer"
    return None


def _stored(value: Any) -> np.ndarray:
    # Observable.update: np.array of the reading, a 1-element array unwrapped, cached as np.array.
    obs = np.array(value)
    return np.array(obs[0] if len(obs.shape) == 1 and obs.shape[0] == 1 else obs)


class FastObservations:
    """Computes ``keys`` (robosuite observable names, ``object-state`` included) from ``rs``'s state.

    Call :meth:`observe` after ``mj_forward`` (the kinematics of the current ``qpos``).
    """

    def __init__(self, rs: Any, keys: Sequence[str]) -> None:
        from robosuite.utils.transform_utils import mat2quat

        reason = unsupported_reason(rs)
        if reason is not None:
            raise ValueError(f"fast observations do not support this env: {reason}")
        self._rs = rs
        self._mat2quat = mat2quat
        self.keys = tuple(keys)
        self._bind()
        self._cache: dict[str, Any] = dict(rs._obs_cache)

    def _bind(self) -> None:
        # Indices and sensors of the current model: robosuite builds a new one on a hard reset.
        rs = self._rs
        self._sim = rs.sim
        robot = rs.robots[0]
        self._prefix = robot.robot_model.naming_prefix
        arm = robot.arms[0]
        self._arm_joints = np.asarray(robot._ref_joint_pos_indexes, dtype=np.int64)
        self._arm_vels = np.asarray(robot._ref_joint_vel_indexes, dtype=np.int64)
        self._grip_joints = np.asarray(robot._ref_gripper_joint_pos_indexes[arm], dtype=np.int64)
        self._grip_vels = np.asarray(robot._ref_gripper_joint_vel_indexes[arm], dtype=np.int64)
        self._eef_site = robot.eef_site_id[arm]
        self._eef_body = rs.sim.model.body_name2id(robot.robot_model.eef_name[arm])
        known = {self._prefix + k for k in ROBOT_KEYS} | {"object-state"}
        unknown = [k for k in self.keys if k not in known]
        if unknown:
            raise ValueError(f"no fast observation for {unknown}")
        objects = [(n, o) for n, o in rs._observables.items() if o.is_enabled() and o.modality == "object"]
        self._object_sensors: list[tuple[str, Callable[[dict[str, Any]], Any]]] = [(n, o._sensor) for n, o in objects]
        self._object_active = [n for n, o in objects if o.is_active()]

    def _robot(self) -> dict[str, np.ndarray]:
        d = self._rs.sim.data._data
        pf = self._prefix
        joint_pos = d.qpos[self._arm_joints]
        xquat = d.xquat[self._eef_body]
        return {
            pf + "joint_pos": joint_pos,
            pf + "joint_pos_cos": np.cos(joint_pos),
            pf + "joint_pos_sin": np.sin(joint_pos),
            pf + "joint_vel": d.qvel[self._arm_vels],
            pf + "joint_acc": d.qacc[self._arm_vels],
            pf + "eef_pos": np.array(d.site_xpos[self._eef_site]),
            pf + "eef_quat": xquat[[1, 2, 3, 0]],
            pf + "eef_quat_site": self._mat2quat(d.site_xmat[self._eef_site].reshape((3, 3))),
            pf + "gripper_qpos": d.qpos[self._grip_joints],
            pf + "gripper_qvel": d.qvel[self._grip_vels],
        }

    def observe(self) -> dict[str, np.ndarray]:
        """The observation dict for :attr:`keys` at the current state."""
        if self._rs.sim is not self._sim:
            self._bind()
        cache = self._cache
        cache.update(self._robot())
        out = {k: cache[k] for k in self.keys if k != "object-state"}
        if "object-state" in self.keys:
            # Twice: a sensor may read another one computed after it (robosuite's order), as
            # robosuite's two forced refreshes see it.
            for _ in range(2):
                for name, sensor in self._object_sensors:
                    cache[name] = _stored(sensor(cache))
            parts = []
            for name in self._object_active:
                value = cache[name]
                parts.append(np.array([value] if type(value) in {int, float} or not value.shape else value))
            out["object-state"] = np.concatenate(parts, axis=-1)
        return out
