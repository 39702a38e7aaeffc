"""The embodiment schema: arms, joints, grippers, observation keys by role, action fields, rate.

An :class:`Embodiment` says, for one dataset, which columns of the action and of each
observation key hold what (a :class:`Field`: columns, :class:`Role`, :class:`ActionKind`,
:class:`~dq_embodiment.units.Unit`, arm) and what the robot's physical facts are (an
:class:`Arm` of :class:`Joint` s with limits and rated speeds, a :class:`Gripper`, an optional
kinematic chain). Consumers ask it; nothing else in DQ names a robot's columns.

>>> from dq_embodiment.robots import ROBOSUITE_PANDA
>>> e = ROBOSUITE_PANDA
>>> e.action_dim, [f.name for f in e.action], e.action_field(ActionKind.GRIPPER_BINARY).cols
(7, ['delta_pos', 'delta_rot', 'gripper'], slice(6, 7, None))
>>> [f.key for f in e.obs_fields(Role.JOINT_POS)]
['robot0_joint_pos']
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any

import numpy as np

from dq_embodiment.units import Unit
from dq_errors import InvalidArgument, NotFound

__all__ = ["Role", "ActionKind", "Joint", "Gripper", "Arm", "Field", "Embodiment", "FieldNotFound"]


class FieldNotFound(NotFound):
    """The embodiment has no column of the role or kind asked for."""


class Role(str, Enum):
    """What an observation column holds."""

    JOINT_POS = "joint_pos"
    JOINT_VEL = "joint_vel"
    EFFORT = "effort"
    EEF_POS = "eef_pos"
    EEF_QUAT = "eef_quat"  # xyzw unit quaternion
    GRIPPER = "gripper"
    OBJECT = "object"
    CAMERA = "camera"
    OTHER = "other"


class ActionKind(str, Enum):
    """What an action column commands."""

    DELTA_EEF_POS = "delta_eef_pos"
    DELTA_EEF_ROT = "delta_eef_rot"  # axis-angle rotation vector
    ABS_EEF_POS = "abs_eef_pos"
    ABS_JOINT_POS = "abs_joint_pos"
    JOINT_VEL = "joint_vel"
    GRIPPER_BINARY = "gripper_binary"  # only the sign counts
    GRIPPER_CONTINUOUS = "gripper_continuous"
    BASE_VEL = "base_vel"
    OTHER = "other"


@dataclass(frozen=True)
class Joint:
    """One joint: limits (rad) and rated no-load speed (rad/s); NaN where not known."""

    name: str
    lower: float = float("nan")
    upper: float = float("nan")
    rated_speed: float = float("nan")


@dataclass(frozen=True)
class Gripper:
    """A gripper: the physical range of its reading (``unit``) and which end is closed."""

    name: str
    low: float
    high: float
    closed: str = "low"  # "low" or "high"
    unit: Unit = Unit.UNKNOWN

    def __post_init__(self) -> None:
        if self.closed not in ("low", "high"):
            raise InvalidArgument(f"Gripper {self.name!r}: closed must be 'low' or 'high', got {self.closed!r}")


@dataclass(frozen=True)
class Arm:
    """One arm: its joints in storage order, its gripper, an optional kinematic chain (joint
    angles in rad -> end-effector position in m, :class:`dq_embodiment.kinematics.Chain`) and an
    optional ``reach_box`` ``((xlo, xhi), (ylo, yhi), (zlo, zhi))`` about its base (m) that the end
    effector cannot leave."""

    name: str
    joints: tuple[Joint, ...]
    gripper: Gripper | None = None
    chain: Any = None
    reach_box: tuple[tuple[float, float], ...] | None = None

    @property
    def limits(self) -> np.ndarray:
        """``(n_joints, 2)`` position limits, rad."""
        return np.array([[j.lower, j.upper] for j in self.joints], dtype=np.float64).reshape(-1, 2)

    @property
    def rated_speeds(self) -> np.ndarray:
        return np.array([j.rated_speed for j in self.joints], dtype=np.float64)


@dataclass(frozen=True)
class Field:
    """Columns ``[start, stop)`` of one stored array (``key``: the action's or an observation's name in the file).

    ``role`` (observations) or ``kind`` (actions) says what they hold, ``unit`` in which unit,
    ``arm`` for which arm (``None``: not an arm's), ``names`` the columns' names where the file
    gives them, ``low``/``high`` a physical range per column where one is known (same unit).
    """

    key: str
    name: str
    start: int
    stop: int
    unit: Unit = Unit.UNKNOWN
    role: Role | None = None
    kind: ActionKind | None = None
    arm: str | None = None
    names: tuple[str, ...] = ()
    low: tuple[float, ...] = ()
    high: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not 0 <= self.start < self.stop:
            raise InvalidArgument(f"Field {self.key}:{self.name}: columns [{self.start}, {self.stop}) are empty or negative")
        for what, v in (("names", self.names), ("low", self.low), ("high", self.high)):
            if v and len(v) != self.width:
                raise InvalidArgument(f"Field {self.key}:{self.name}: {len(v)} {what} for {self.width} columns")

    @property
    def cols(self) -> slice:
        return slice(self.start, self.stop)

    @property
    def width(self) -> int:
        return self.stop - self.start

    def shifted(self, by: int, **changes: Any) -> Field:
        return replace(self, start=self.start + by, stop=self.stop + by, **changes)


@dataclass(frozen=True)
class Embodiment:
    """Everything DQ knows about the robot of one dataset.

    ``known`` is False for a robot DQ has no descriptor of (its columns come from the file's
    names only; checks run against the data's own ranges and say "robot unknown").
    ``rate_hz`` is the control rate (``None``: the file does not say). ``notes`` are the
    assumptions a report states (units detected, names not trusted, ...).
    """

    name: str
    arms: tuple[Arm, ...]
    action: tuple[Field, ...]
    action_dim: int
    obs: tuple[Field, ...] = ()
    rate_hz: float | None = None
    known: bool = True
    source: str = ""
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        for f in self.action:
            if f.kind is None or f.stop > self.action_dim:
                raise InvalidArgument(f"{self.name}: action field {f.name!r} needs a kind and columns within "
                                      f"{self.action_dim}")
        for f in self.obs:
            if f.role is None:
                raise InvalidArgument(f"{self.name}: observation field {f.key}:{f.name} has no role")

    # -- lookups ------------------------------------------------------------------------------------
    def arm(self, name: str) -> Arm:
        for a in self.arms:
            if a.name == name:
                return a
        raise FieldNotFound(f"{self.name}: no arm {name!r} (arms: {[a.name for a in self.arms]})")

    def action_fields(self, *kinds: ActionKind, arm: str | None = None) -> tuple[Field, ...]:
        return tuple(f for f in self.action if (not kinds or f.kind in kinds) and (arm is None or f.arm == arm))

    def action_field(self, *kinds: ActionKind, arm: str | None = None) -> Field:
        found = self.action_fields(*kinds, arm=arm)
        if len(found) != 1:
            raise FieldNotFound(f"{self.name}: {len(found)} action fields of kind {[k.value for k in kinds]}"
                                f"{'' if arm is None else f' on arm {arm!r}'} (want one)")
        return found[0]

    def obs_fields(self, *roles: Role, arm: str | None = None) -> tuple[Field, ...]:
        return tuple(f for f in self.obs if (not roles or f.role in roles) and (arm is None or f.arm == arm))

    def obs_field(self, role: Role, arm: str | None = None) -> Field:
        found = self.obs_fields(role, arm=arm)
        if len(found) != 1:
            raise FieldNotFound(f"{self.name}: {len(found)} observation fields of role {role.value!r}"
                                f"{'' if arm is None else f' on arm {arm!r}'} (want one)")
        return found[0]

    @property
    def action_names(self) -> tuple[str, ...] | None:
        """One name per action column where every field names its columns, else ``None``."""
        names = [""] * self.action_dim
        for f in self.action:
            if not f.names:
                return None
            names[f.cols] = f.names
        return tuple(names) if all(names) else None

    def obs_keys(self, *roles: Role) -> tuple[str, ...]:
        """The storage keys holding columns of ``roles`` (in the order of ``roles``), each once."""
        return tuple(dict.fromkeys(f.key for r in roles for f in self.obs_fields(r)))

    # -- whole-robot facts ------------------------------------------------------------------------------
    @property
    def joints(self) -> tuple[Joint, ...]:
        return tuple(j for a in self.arms for j in a.joints)

    @property
    def joint_limits(self) -> np.ndarray:
        """``(n_joints, 2)`` over every arm, rad (NaN where unknown)."""
        return Arm("all", self.joints).limits

    @property
    def rated_speeds(self) -> np.ndarray:
        """``(n_joints,)`` rated joint speeds over every arm, rad/s (NaN where unknown)."""
        return Arm("all", self.joints).rated_speeds

    def proprio_ranges(self, base: tuple[float, float, float] | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``key -> (low, high)`` per column of every observation key with a physical range (its
        fields' ``low``/``high``, NaN for columns without one) and, given the arm's ``base``
        position, the end-effector position within the arm's reach box about it."""
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        widths: dict[str, int] = {}
        for f in self.obs:
            widths[f.key] = max(widths.get(f.key, 0), f.stop)
        for f in self.obs:
            lo_hi: tuple[tuple[float, ...], tuple[float, ...]] | None = (f.low, f.high) if f.low else None
            if lo_hi is None and f.role is Role.EEF_POS and base is not None and f.width == 3:
                box = next((a.reach_box for a in self.arms if a.name == (f.arm or "") and a.reach_box), None)
                if box is not None:
                    b = np.asarray(box, dtype=np.float64)
                    c = np.asarray(base, dtype=np.float64)
                    lo_hi = (tuple(c + b[:, 0]), tuple(c + b[:, 1]))
            if lo_hi is None:
                continue
            lo, hi = out.setdefault(f.key, (np.full(widths[f.key], np.nan), np.full(widths[f.key], np.nan)))
            lo[f.cols], hi[f.cols] = lo_hi
        return out

    @property
    def required_obs(self) -> tuple[str, ...]:
        """The observation keys every episode must carry (joint positions and velocities, end effector)."""
        return self.obs_keys(Role.EEF_POS, Role.JOINT_POS, Role.JOINT_VEL)

    @property
    def frozen_obs(self) -> tuple[str, ...]:
        """Sensors whose exact repeats over several steps mean a frozen reading."""
        return self.obs_keys(Role.JOINT_POS, Role.EEF_POS)

    @property
    def unit_quat_obs(self) -> tuple[str, ...]:
        """Keys holding an orientation quaternion (unit norm)."""
        return self.obs_keys(Role.EEF_QUAT)

    def with_rate(self, rate_hz: float | None) -> Embodiment:
        return replace(self, rate_hz=rate_hz)

    def with_notes(self, *notes: str) -> Embodiment:
        return replace(self, notes=(*self.notes, *notes))
