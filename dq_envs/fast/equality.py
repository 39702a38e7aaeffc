"""Side-by-side check of the fast path against robosuite's own ``step``.

:func:`compare` builds the task twice (``fast=False`` and ``fast=True``) on the same compiled model,
resets both with the same seeds, feeds both the same actions (chosen by an action source that sees
the robosuite-path env) and compares, after every reset and step, the MuJoCo state, every
observation key, the reward, ``is_success`` and ``task_stage``. Used by the test suite (a few seeds
and steps per env) and by ``benchmarks/check_fast_equality.py`` (20 seeds x 500 steps per action
source).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Comparison", "compare", "random_actions", "ActionSource"]

# (env on robosuite's path, its last observation, step index) -> action
ActionSource = Callable[[Any, dict[str, np.ndarray], int], np.ndarray]


def random_actions(seed: int) -> ActionSource:
    """Uniform actions in [-1, 1]^7 from ``seed``."""
    rng = np.random.default_rng(seed)
    return lambda env, obs, t: rng.uniform(-1.0, 1.0, env.action_space.shape)


@dataclass
class Comparison:
    """What :func:`compare` found: ``worst[quantity]`` is the largest absolute difference (0.0: bit-equal)."""

    task: str
    steps: int = 0
    episodes: int = 0
    worst: dict[str, float] = field(default_factory=dict)
    first_difference: str | None = None
    successes: tuple[int, int] = (0, 0)

    @property
    def equal(self) -> bool:
        return self.first_difference is None

    def _note(self, name: str, a: Any, b: Any, where: str) -> None:
        a_arr, b_arr = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        same = a_arr.shape == b_arr.shape and bool(np.array_equal(a_arr, b_arr))
        diff = 0.0 if same else (float(np.max(np.abs(a_arr - b_arr))) if a_arr.shape == b_arr.shape else np.inf)
        self.worst[name] = max(self.worst.get(name, 0.0), diff)
        if not same and self.first_difference is None:
            self.first_difference = f"{name} at {where} (|diff| {diff:.3g})"


def compare(task: str, seeds: Iterable[int], steps: int, source: Callable[[int], ActionSource] = random_actions,
            **env_kwargs: Any) -> Comparison:
    """Run both paths over ``seeds`` x ``steps`` with actions from ``source(seed)``; see the module docstring."""
    from dq_envs.config import TASKS
    from dq_envs.robosuite_env import RobosuiteEnv, robosuite_kwargs

    # Some tasks draw model geometry from robosuite's generator at construction (Lift's cube
    # size, which the placement sampler reads too): construct both from one robosuite seed.
    kwargs = dict(env_kwargs.pop("env_kwargs", None) or robosuite_kwargs(TASKS[task]))
    kwargs.setdefault("seed", 0)
    env_a = RobosuiteEnv(task=task, fast=False, env_kwargs=kwargs, **env_kwargs)
    env_b = RobosuiteEnv(task=task, fast=True, env_kwargs=kwargs, **env_kwargs)
    out = Comparison(task=task)
    try:
        wins = [0, 0]
        for seed in seeds:
            obs_a, info_a = env_a.reset(seed=seed)
            obs_b, info_b = env_b.reset(seed=seed)
            _compare_step(out, (obs_a, 0.0, info_a), (obs_b, 0.0, info_b), f"seed {seed} reset")
            act = source(seed)
            for t in range(steps):
                action = np.asarray(act(env_a, obs_a, t), dtype=np.float64)
                obs_a, rew_a, _, _, info_a = env_a.step(action)
                obs_b, rew_b, _, _, info_b = env_b.step(action)
                _compare_step(out, (obs_a, rew_a, info_a), (obs_b, rew_b, info_b), f"seed {seed} step {t}")
                out.steps += 1
            wins[0] += bool(info_a["is_success"])
            wins[1] += bool(info_b["is_success"])
            out.episodes += 1
        out.successes = (wins[0], wins[1])
    finally:
        env_a.close()
        env_b.close()
    return out


def _compare_step(out: Comparison, a: tuple[Any, float, dict[str, Any]], b: tuple[Any, float, dict[str, Any]],
                  where: str) -> None:
    (obs_a, rew_a, info_a), (obs_b, rew_b, info_b) = a, b
    out._note("state", info_a["state"], info_b["state"], where)
    for key in obs_a:
        out._note(f"obs.{key}", obs_a[key], obs_b.get(key, np.full_like(obs_a[key], np.nan)), where)
    out._note("reward", rew_a, rew_b, where)
    out._note("is_success", info_a["is_success"], info_b["is_success"], where)
    out._note("task_stage", info_a["task_stage"], info_b["task_stage"], where)
