"""ALOHA as ACT records it: the per-episode HDF5 files of tonyzhaozh/act, tonyzhaozh/aloha and
MarkFzp/act-plus-plus.

The columns of ``/action`` and ``/observations/qpos`` (and ``qvel`` / ``effort``) are LeRobot's
``aloha`` layout (:data:`~dq_embodiment.lerobot.ROBOT_TYPES`): per arm, left first, the six
ViperX joints (waist, shoulder, elbow, forearm_roll, wrist_angle, wrist_rotate; rad) and the
gripper normalised to 0 closed .. 1 open. ACT steps at ``DT = 0.02`` s (its ``constants.py``):
50 Hz. act-plus-plus's mobile ALOHA adds ``/base_action``: the base's linear and angular
velocity commands.

>>> ACT_ALOHA.action_dim, ACT_ALOHA.rate_hz, [a.name for a in ACT_ALOHA.arms]
(14, 50.0, ['left', 'right'])
>>> [(f.key, f.name, f.start, f.stop) for f in ACT_ALOHA.obs][:2]
[('qpos', 'left_joints', 0, 6), ('qpos', 'left_gripper', 6, 7)]
>>> act_state_width(ACT_ALOHA)
14
"""

from __future__ import annotations

from dataclasses import replace

from dq_embodiment.lerobot import ROBOT_TYPES, embodiment_from_info
from dq_embodiment.schema import Embodiment

__all__ = ["ACT_RATE_HZ", "ACT_STATE_KEY", "BASE_ACTION_WIDTH", "ACT_ALOHA", "act_embodiment", "act_state_width"]

ACT_RATE_HZ = 50.0  # ACT constants.py: DT = 0.02
ACT_STATE_KEY = "qpos"  # /observations/qpos: the joint positions the embodiment's obs fields describe
BASE_ACTION_WIDTH = 2  # act-plus-plus /base_action: linear and angular velocity of the mobile base


def act_embodiment(state_key: str = ACT_STATE_KEY) -> Embodiment:
    """ALOHA's embodiment with its obs fields keyed ``state_key`` (the obs key the joint positions
    are read under), at ACT's 50 Hz."""
    model, prefixes = ROBOT_TYPES["aloha"]
    per_arm = (*model.joint_names, *((model.gripper,) if model.gripper else ()))
    names = [f"{p}{n}" for p in prefixes for n in per_arm]
    vec = {"dtype": "float32", "shape": [len(names)], "names": names}
    emb = embodiment_from_info({"robot_type": "aloha", "fps": ACT_RATE_HZ, "features": {"action": vec, "observation.state": vec}},
                               source="ACT / ALOHA HDF5")
    return replace(emb, obs=tuple(replace(f, key=state_key) for f in emb.obs),
                   source="ACT / ALOHA HDF5 episodes (tonyzhaozh/act layout: LeRobot's aloha columns)")


def act_state_width(emb: Embodiment, state_key: str = ACT_STATE_KEY) -> int:
    """The width of the joint-position vector ``state_key`` (``qpos``; ``qvel`` and ``effort`` share it)."""
    return max((f.stop for f in emb.obs if f.key == state_key), default=emb.action_dim)


ACT_ALOHA = act_embodiment()
