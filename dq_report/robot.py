"""The report's robot section and the joint columns its per-joint figures plot, both read from the
dataset's embodiment (:mod:`dq_embodiment`): arms, joints, grippers, the stored fields with their
units, the control rate and the assumptions the embodiment notes (units assumed, names not
trusted, ...). Nothing here names a robot's columns; the embodiment does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dq_embodiment.schema import Arm, Embodiment, Field, Role

__all__ = ["PLOTTED_ROLES", "JointColumn", "arm_groups", "robot_section", "sample_episodes"]

# Observation roles the per-joint figures plot, one panel per column: joint positions, then the gripper.
PLOTTED_ROLES = (Role.JOINT_POS, Role.GRIPPER)


@dataclass(frozen=True)
class JointColumn:
    """One panel of a per-joint figure: column ``col`` of observation ``key``, its label and unit,
    and the physical range of the column where the embodiment gives one (same unit; NaN if not)."""

    key: str
    col: int
    label: str
    unit: str
    low: float = float("nan")
    high: float = float("nan")


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _field(f: Field) -> dict[str, Any]:
    what = f.role if f.role is not None else f.kind
    return {"key": f.key, "name": f.name, "columns": f"{f.start}:{f.stop}", "width": f.width,
            "what": None if what is None else what.value, "unit": f.unit.value, "arm": f.arm,
            "names": list(f.names)}


def _arm(a: Arm) -> dict[str, Any]:
    g = a.gripper
    return {"name": a.name or None,
            "joints": [{"name": j.name, "lower": _finite(j.lower), "upper": _finite(j.upper),
                        "rated_speed": _finite(j.rated_speed)} for j in a.joints],
            "gripper": None if g is None else {"name": g.name, "low": g.low, "high": g.high, "closed": g.closed,
                                               "unit": g.unit.value},
            "kinematic_chain": a.chain is not None}


def robot_section(robot: Embodiment | None, why_unknown: str | None = None) -> dict[str, Any]:
    """The robot as the report states it: name, whether DQ has a descriptor of it, where the facts
    come from, rate, arms with joints (limits in rad, rated speeds in rad/s) and grippers, every
    stored field with its unit, and the embodiment's notes (its assumptions)."""
    if robot is None:
        return {"name": None, "known": False, "source": None, "rate_hz": None, "arms": [], "observation": [],
                "action": [], "notes": [why_unknown or "no robot descriptor"]}
    return {"name": robot.name, "known": robot.known, "source": robot.source, "rate_hz": robot.rate_hz,
            "action_dim": robot.action_dim, "arms": [_arm(a) for a in robot.arms],
            "observation": [_field(f) for f in robot.obs], "action": [_field(f) for f in robot.action],
            "notes": list(robot.notes)}


def _labels(f: Field, arm: Arm | None, joint_fields: list[Field]) -> list[str]:
    """Column labels: the field's own names, else the arm's joint names where its joint-position
    fields together hold exactly its joints, else ``<field>[i]``."""
    if f.names:
        return list(f.names)
    if arm is not None and f.role is Role.JOINT_POS and sum(g.width for g in joint_fields) == len(arm.joints):
        offset = sum(g.width for g in joint_fields[:joint_fields.index(f)])
        return [arm.joints[offset + i].name for i in range(f.width)]
    return [f"{f.name}[{i}]" for i in range(f.width)]


def _columns(fields: list[Field], arm: Arm | None) -> list[JointColumn]:
    joint_fields = [f for f in fields if f.role is Role.JOINT_POS]
    cols = []
    for f in fields:
        for i, label in enumerate(_labels(f, arm, joint_fields)):
            lo = f.low[i] if f.low else float("nan")
            hi = f.high[i] if f.high else float("nan")
            cols.append(JointColumn(f.key, f.start + i, label, f.unit.value, float(lo), float(hi)))
    return cols


def arm_groups(robot: Embodiment | None) -> list[tuple[str, list[JointColumn]]]:
    """``[(arm label, its panels)]`` in the embodiment's arm order: each arm's joint-position
    columns, then its gripper's; fields of no arm form a last group ``other``. An arm without a
    name (a single-arm robot) is labelled with the robot's name."""
    if robot is None:
        return []
    plotted = [f for r in PLOTTED_ROLES for f in robot.obs_fields(r)]
    owners = [a.name or None for a in robot.arms]
    out = [(owner or robot.name, _columns([f for f in plotted if f.arm == owner], arm)) for owner, arm in zip(owners, robot.arms)]
    out.append(("other", _columns([f for f in plotted if f.arm not in owners], None)))
    return [(label, cols) for label, cols in out if cols]


def sample_episodes(names: list[str], k: int) -> list[str]:
    """At most ``k`` of ``names``, evenly spread over them (first and last included), in order.

    >>> sample_episodes([f"demo_{i}" for i in range(10)], 4)
    ['demo_0', 'demo_3', 'demo_6', 'demo_9']
    """
    if len(names) <= k:
        return list(names)
    idx = np.unique(np.round(np.linspace(0, len(names) - 1, k)).astype(int))
    return [names[i] for i in idx]
