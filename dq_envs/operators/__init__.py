"""Scripted demonstrators for the suite's tasks and a model of human operators of graded skill.

Importing this package does not import robosuite; the expert reads a robosuite env it is given.
"""

from dq_envs.operators.profiles import (
    EXPERT,
    TIERS,
    OperatorProfile,
    Tier,
    sample_operator,
)
from dq_envs.operators.square_expert import Phase, SquareExpert

__all__ = ["EXPERT", "TIERS", "OperatorProfile", "Phase", "SquareExpert", "Tier", "sample_operator"]
