"""The suite's fast stepping path: robosuite's dynamics and observations without its Python overhead.

:class:`~dq_envs.fast.stepper.FastStepper` replaces ``robosuite_env.step`` for the configuration the
suite registers (one Panda, robosuite's ``BASIC`` composite controller with the arm on OSC_POSE
delta input and the default gripper, ``lite_physics``); :func:`~dq_envs.fast.stepper.unsupported_reason`
tells every other configuration apart, and :class:`~dq_envs.robosuite_env.RobosuiteEnv` then steps through
robosuite. :class:`~dq_envs.fast.observations.FastObservations` computes the observation keys asked
for from the current state. Both give robosuite's numbers bit for bit.

Importing this package imports robosuite and numba; ``import dq_envs`` does not import it.
"""

from __future__ import annotations

from dq_envs.fast.stepper import SUPPORTED_ROBOSUITE, FastStepper, unsupported_reason

__all__ = ["FastStepper", "unsupported_reason", "SUPPORTED_ROBOSUITE"]
