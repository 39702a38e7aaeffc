"""DQ's embodiment schema: every fact about the robot a dataset was recorded on, in one place.

A robot is one or more arms (named joints with limits and rated speeds, an optional kinematic
chain to an end-effector frame), grippers (a column, its range and which end is closed), the
observation keys by role, the action fields with their kind and units, and the control rate.
Metrics, gates, wrappers and exports ask an :class:`~dq_embodiment.schema.Embodiment` for widths,
slices, units and limits; none holds a robot literal.
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (pins the kernels before numpy loads: see dq_numerics)
