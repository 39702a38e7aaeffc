"""Adapters that make other actors :class:`~dq_policies.protocol.Policy` objects.

* :class:`CallablePolicy` - a plain function ``fn(obs) -> action`` (optionally ``fn(obs, rng)``);
* :class:`ScriptedOperatorPolicy` - the suite's scripted Square operators (the noise-free expert, or
  an operator personality of a skill tier), which read the simulator they are handed at ``reset``;
* :class:`SB3Policy` - a Stable-Baselines3 model, acting through ``predict(obs, deterministic=True)``;
* :class:`RandomPolicy` - uniform random actions, seeded per episode (a baseline and a test actor).

Every adapter validates what it is given in its constructor and raises :class:`PolicyError`.

>>> import numpy as np
>>> p = CallablePolicy(lambda obs: np.zeros(7), policy_id="zeros")
>>> p.reset(seed=0); p.act({"x": np.zeros(3)}).tolist() == [0.0] * 7
True
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from dq_policies.protocol import Policy, PolicyError, Seeds, row_seeds

__all__ = [
    "CallablePolicy",
    "RandomPolicy",
    "SB3Policy",
    "ScriptedOperatorPolicy",
    "batch_by_row",
]

def batch_by_row(policy: Policy, obs: Mapping[str, np.ndarray]) -> np.ndarray:
    """``act_batch`` for policies without a batched form: ``act`` on each row, stacked."""
    n = len(next(iter(obs.values())))
    return np.stack([policy.act({k: np.asarray(v)[i] for k, v in obs.items()}) for i in range(n)])


class CallablePolicy(Policy):
    """A function as a policy: ``fn(obs) -> action``, or ``fn(obs, rng) -> action``.

    When ``fn`` takes two arguments it receives a ``numpy.random.Generator`` seeded from the
    episode's policy seed at every ``reset(seed=...)``. The engine runs it one episode at a time
    (``max_batch = 1``): ``act_batch`` calls ``fn`` row by row with one generator.
    """

    max_batch = 1

    def __init__(self, fn: Callable[..., Any], policy_id: str = "callable") -> None:
        if not callable(fn):
            raise PolicyError(f"CallablePolicy needs a callable fn(obs) -> action, got {type(fn).__name__}")
        try:
            n_params = len(inspect.signature(fn).parameters)
        except (TypeError, ValueError):  # builtins without a signature: call with obs only
            n_params = 1
        self.fn = fn
        self.policy_id = str(policy_id)
        self._with_rng = n_params >= 2
        self._rng = np.random.default_rng()

    def reset(self, *, seed: Seeds = None, env: Any | None = None, n: int = 1) -> None:
        self._rng = np.random.default_rng(row_seeds(seed, n, self.policy_id)[0])

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        out = self.fn(obs, self._rng) if self._with_rng else self.fn(obs)
        return np.asarray(out, dtype=np.float64)

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return batch_by_row(self, obs)


def _default_action_dim() -> int:
    """The action width of the suite's default task's robot."""
    from dq_embodiment.robomimic import ROBOSUITE_ROBOTS
    from dq_envs.config import DEFAULT_TASK, TASKS

    return ROBOSUITE_ROBOTS[TASKS[DEFAULT_TASK].robot].action_dim


class RandomPolicy(Policy):
    """Uniform actions in ``[-1, 1]^action_dim``, a pure function of the episode's policy seed
    (of each env's seed when ``reset`` gets one per env).

    ``action_dim`` defaults to the width of the env's action space at ``reset(env=...)``, and to
    the suite's default task's robot before any env is seen.
    """

    def __init__(self, action_dim: int | None = None, policy_id: str = "random") -> None:
        if action_dim is not None and (int(action_dim) != action_dim or action_dim < 1):
            raise PolicyError(f"action_dim must be a positive integer, got {action_dim!r}")
        self._fixed = action_dim is not None
        self.action_dim = int(action_dim) if action_dim is not None else _default_action_dim()
        self.policy_id = policy_id
        self._rngs = [np.random.default_rng()]
        self._n = 1

    def reset(self, *, seed: Seeds = None, env: Any | None = None, n: int = 1) -> None:
        self._rngs = [np.random.default_rng(s) for s in row_seeds(seed, n, self.policy_id)]
        self._n = n
        shape = getattr(getattr(env, "action_space", None), "shape", None)
        if not self._fixed and shape:
            self.action_dim = int(shape[-1])

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self._rngs[0].uniform(-1.0, 1.0, self.action_dim)

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if len(self._rngs) == 1:
            return self._rngs[0].uniform(-1.0, 1.0, (self._n, self.action_dim))
        return np.stack([g.uniform(-1.0, 1.0, self.action_dim) for g in self._rngs])


class ScriptedOperatorPolicy(Policy):
    """A scripted Square operator (:class:`dq_envs.operators.SquareExpert`) as a policy.

    ``reset(seed=s, env=u)`` needs the unwrapped DQ env ``u`` (the operator reads its simulator)
    and starts a new operator episode whose per-episode randomness comes from
    ``numpy.random.default_rng([s, 7])`` (what ``dq collect`` has always used). The observation
    passed to :meth:`act` is not used: the operator observes the simulator directly.

    ``done`` is true once the operator has released the nut and retreated (the episode may end);
    ``episode_info()`` gives ``grasp_attempts`` for the episode's metadata. One simulator per
    operator: ``max_batch = 1``.
    """

    max_batch = 1

    def __init__(self, profile: Any, policy_id: str) -> None:
        from dq_envs.operators import OperatorProfile

        if not isinstance(profile, OperatorProfile):
            raise PolicyError(f"profile must be an OperatorProfile, got {type(profile).__name__}")
        self.profile = profile
        self.policy_id = policy_id
        self._expert: Any = None

    def reset(self, *, seed: Seeds = None, env: Any | None = None, n: int = 1) -> None:
        from dq_envs.operators import SquareExpert
        from dq_envs.operators.roster import SCRIPTED_TASKS

        if n != 1:
            raise PolicyError(f"{self.policy_id}: a scripted operator drives one simulator (n=1), got n={n}")
        task = getattr(getattr(env, "task", None), "name", None)
        if env is None or not hasattr(env, "robosuite_env"):
            raise PolicyError(f"{self.policy_id}: reset(env=...) needs the unwrapped DQ env (env.unwrapped)")
        if task not in SCRIPTED_TASKS:
            raise PolicyError(f"{self.policy_id}: no scripted operator for task {task!r} (have {list(SCRIPTED_TASKS)})")
        first = row_seeds(seed, n, self.policy_id)[0]
        rng = np.random.default_rng([first, 7]) if first is not None else np.random.default_rng()
        self._expert = SquareExpert(env.robosuite_env, self.profile, rng)

    def _require(self) -> Any:
        if self._expert is None:
            raise PolicyError(f"{self.policy_id}: call reset(env=...) before act()")
        return self._expert

    @property
    def done(self) -> bool:
        return bool(self._expert is not None and self._expert.done)

    def episode_info(self) -> dict[str, Any]:
        return {"grasp_attempts": int(self._require().grasp_attempts)}

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self._require().act()

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        raise PolicyError(f"{self.policy_id}: scripted operators have no batched form (one simulator each)")


_SB3_ALGOS = ("PPO", "SAC", "TD3", "A2C", "DDPG", "DQN")


class SB3Policy(Policy):
    """A Stable-Baselines3 model as a policy: ``model.predict(obs, deterministic=True)``.

    Models trained on the env's ``Dict`` observations (``MultiInputPolicy``) get the dict,
    restricted to the model's keys; models trained through ``FlattenObservation`` get the
    observation flattened with the env's ``Dict`` space (``gymnasium.spaces.flatten``), which the
    adapter takes from ``reset(env=...)`` or from ``obs_space``.
    """

    def __init__(self, model: Any, policy_id: str = "sb3", obs_space: Any | None = None) -> None:
        if not hasattr(model, "predict") or not hasattr(model, "observation_space"):
            raise PolicyError(f"{policy_id}: not a Stable-Baselines3 model (no predict/observation_space)")
        self.model = model
        self.policy_id = policy_id
        self._env_space = obs_space

    @classmethod
    def load(cls, path: str | Path, algo: str | None = None, device: str = "cpu") -> SB3Policy:
        """Load ``path`` (a ``.zip`` saved by ``model.save``) with ``algo`` or, unset, the first
        SB3 algorithm that loads it. SB3 zips hold cloudpickled objects: load only your own."""
        import stable_baselines3 as sb3

        p = Path(path)
        if not p.is_file():
            raise PolicyError(f"sb3:{path}: no such file")
        names = (algo.upper(),) if algo else _SB3_ALGOS
        errors = []
        for name in names:
            klass = getattr(sb3, name, None)
            if klass is None:
                raise PolicyError(f"sb3:{path}: unknown algorithm {algo!r} (have {list(_SB3_ALGOS)})")
            try:
                return cls(klass.load(str(p), device=device), policy_id=f"sb3:{p}")
            except Exception as exc:  # noqa: BLE001 - SB3 raises many types for a mismatching algorithm
                errors.append(f"{name}: {type(exc).__name__}: {exc}"[:200])
        raise PolicyError(f"sb3:{path}: could not load as {', '.join(names)}: " + " | ".join(errors))

    def reset(self, *, seed: Seeds = None, env: Any | None = None, n: int = 1) -> None:
        if env is not None:
            self._env_space = env.observation_space

    def _model_obs(self, obs: Mapping[str, np.ndarray], batched: bool) -> Any:
        import gymnasium as gym

        space = self.model.observation_space
        if isinstance(space, gym.spaces.Dict):
            return {k: np.asarray(obs[k]) for k in space.spaces}
        if self._env_space is None:
            raise PolicyError(f"{self.policy_id}: the model takes flat observations; pass reset(env=...) "
                              "so the adapter can flatten the env's Dict observation")
        if batched:
            n = len(next(iter(obs.values())))
            return np.stack([np.asarray(gym.spaces.flatten(self._env_space, {k: v[i] for k, v in obs.items()}))
                             for i in range(n)])
        return gym.spaces.flatten(self._env_space, dict(obs))

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        action, _ = self.model.predict(self._model_obs(obs, False), deterministic=True)
        return np.asarray(action, dtype=np.float64)

    def act_batch(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        action, _ = self.model.predict(self._model_obs(obs, True), deterministic=True)
        return np.asarray(action, dtype=np.float64)
