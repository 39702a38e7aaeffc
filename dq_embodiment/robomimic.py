"""The embodiment of a robomimic file: the robot robosuite's ``env_kwargs["robots"]`` names.

A robomimic file stores robosuite's observation keys (``robot0_*``) and the OSC_POSE actions of
its controller; :data:`ROBOSUITE_ROBOTS` maps robosuite's robot class to the descriptor of that
layout. The control rate is the file's ``control_freq`` when the caller passes it.

>>> robosuite_embodiment("Panda", 10).rate_hz
10.0
"""

from __future__ import annotations

from dq_embodiment.robots import ROBOSUITE_PANDA
from dq_embodiment.schema import Embodiment

__all__ = ["ROBOSUITE_ROBOTS", "robosuite_embodiment"]

ROBOSUITE_ROBOTS: dict[str, Embodiment] = {"Panda": ROBOSUITE_PANDA}


def robosuite_embodiment(robot: str, control_freq: float | None = None) -> Embodiment | None:
    """The descriptor of robosuite robot class ``robot`` (``None`` where DQ ships none), at ``control_freq`` Hz."""
    emb = ROBOSUITE_ROBOTS.get(robot)
    if emb is None or control_freq is None:
        return emb
    return emb.with_rate(float(control_freq))
