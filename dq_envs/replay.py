"""Replay checks: does a recorded episode reproduce in an env rebuilt from its metadata?

Two checks, on plain arrays (this module does not know any file format; ``dq_cli`` and the
tests feed it what the dataset reader returns):

* **state replay** - ``reset_to(states[t])`` must reproduce ``obs[t]`` (exactly, for files
  recorded by this suite; to about 1e-6 when the model is recompiled from the stored XML);
* **action replay** - from ``states[0]``, stepping the executed actions (the noisy ones when
  a noise wrapper was used, else the labels) must follow ``states`` to simulator tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from dq_envs.robosuite_env import RobosuiteEnv

__all__ = ["ReplayReport", "replay_episode", "env_from_args"]


@dataclass
class ReplayReport:
    """Largest absolute differences found (``obs_error`` per key, ``state_error`` over the states)."""

    obs_error: dict[str, float] = field(default_factory=dict)
    action_replay_state_error: float | None = None
    steps_checked: int = 0

    @property
    def max_obs_error(self) -> float:
        return max(self.obs_error.values(), default=0.0)

    def ok(self, obs_atol: float = 1e-6, state_atol: float = 1e-3) -> bool:
        state_ok = self.action_replay_state_error is None or self.action_replay_state_error <= state_atol
        return self.max_obs_error <= obs_atol and state_ok


def replay_episode(
    env: RobosuiteEnv,
    states: np.ndarray,
    obs: Mapping[str, np.ndarray],
    actions: np.ndarray | None = None,
    model_xml: str | None = None,
    every: int = 1,
) -> ReplayReport:
    """Check one episode against ``env`` (see the module docstring).

    Args:
        env: the env rebuilt with :meth:`RobosuiteEnv.from_env_args` (unwrapped).
        states: ``(T, D)`` flattened MuJoCo states; ``obs``: ``{key: (T, ...)}`` recorded obs.
        actions: ``(T, 7)`` actions the env executed; ``None`` skips the action replay.
        model_xml: the episode's ``model_file``; loaded once first when given.
        every: check every ``every``-th state (1: all).
    """
    report = ReplayReport()
    keys = [k for k in obs if k in env.obs_keys]
    if model_xml is not None:
        env.reset_to(states[0], model_xml=model_xml)
    for t in range(0, len(states), max(1, every)):
        got, _ = env.reset_to(states[t])
        for k in keys:
            err = float(np.max(np.abs(got[k] - np.asarray(obs[k][t]))))
            report.obs_error[k] = max(report.obs_error.get(k, 0.0), err)
        report.steps_checked += 1
    if actions is not None:
        env.reset_to(states[0])
        worst = 0.0
        for t in range(len(actions) - 1):
            _, _, _, _, info = env.step(np.asarray(actions[t]))
            worst = max(worst, float(np.max(np.abs(info["state"][1:] - states[t + 1][1:]))))
        report.action_replay_state_error = worst
    return report


def env_from_args(env_args: Mapping[str, Any], obs_keys: list[str] | None = None) -> RobosuiteEnv:
    """An unwrapped env for :func:`replay_episode` from a dataset's ``env_args``."""
    return RobosuiteEnv.from_env_args(dict(env_args), obs_keys=obs_keys)
