"""Gaussian action-noise injection (the curation study, section 3.3, eq. 1).

``a_exec = clip(a + eps, -1, 1)``, ``eps ~ N(0, sigma^2 I)`` on the chosen action dimensions.
The default (:func:`noise_dims`) is every action column the env's embodiment
(``env.unwrapped.embodiment``, a :class:`~dq_embodiment.schema.Embodiment`) does not name a
gripper: robosuite's 6 OSC deltas, not the binary gripper; an env without an embodiment gets
every dimension.
"""

from __future__ import annotations

from typing import Any, Sequence, cast

import gymnasium as gym
import numpy as np

from dq_embodiment.schema import ActionKind, Embodiment
from dq_errors import InvalidArgument


class UnsupportedSpaceError(InvalidArgument, TypeError):
    """The wrapped env's action space is not one this wrapper handles (also a ``TypeError``)."""


__all__ = ["ActionNoise", "noise_dims"]

_GRIPPERS = (ActionKind.GRIPPER_BINARY, ActionKind.GRIPPER_CONTINUOUS)


def noise_dims(env: gym.Env, width: int) -> tuple[int, ...]:
    """The action columns noise goes on by default: those the env's embodiment does not name a gripper.

    >>> noise_dims(gym.make("Pendulum-v1"), 1)
    (0,)
    """
    emb = getattr(env.unwrapped, "embodiment", None)
    if not isinstance(emb, Embodiment) or emb.action_dim != width:
        return tuple(range(width))
    grip = {i for f in emb.action_fields(*_GRIPPERS) for i in range(f.start, f.stop)}
    return tuple(i for i in range(width) if i not in grip)

# Mixed into the reset seed so that the noise stream differs from any stream seeded with the
# same integer elsewhere (the env's own generator, a policy's).
_NOISE_STREAM = 0x5EED_A0153


class ActionNoise(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """Step the env with ``clip(a + eps, low, high)``; report the executed action and the noise.

    Args:
        env: an env with a ``Box`` action space.
        sigma: standard deviation, a scalar or one value per entry of ``dims``; finite, >= 0.
        dims: action dimensions that receive noise (default :func:`noise_dims`: not the gripper).

    The wrapper owns its generator: ``reset(seed=s)`` reseeds it from
    ``SeedSequence([s, stream])``; an unseeded first reset draws fresh entropy; later unseeded
    resets continue the stream. It never draws from the env's ``np_random`` (that would shift the
    simulator's own random stream). ``info["executed_action"]`` and ``info["action_noise"]``
    hold what the env saw, for :class:`dq_wrappers.RecordEpisodes` to store beside the label.

    Example:
        >>> import numpy as np, gymnasium as gym
        >>> from dq_wrappers import ActionNoise
        >>> ActionNoise(gym.make("Pendulum-v1"), sigma=0.1, dims=[0]).sigma.tolist()
        [0.1]
        >>> ActionNoise(gym.make("Pendulum-v1"), sigma=-1.0, dims=[0])
        Traceback (most recent call last):
        ...
        dq_errors.InvalidArgument: sigma must be finite and >= 0, got [-1.0]
    """

    def __init__(
        self,
        env: gym.Env,
        sigma: float | Sequence[float] = 0.05,
        dims: Sequence[int] | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, sigma=sigma if np.isscalar(sigma) else list(map(float, cast("Sequence[float]", sigma))),
            dims=None if dims is None else list(map(int, dims)),
        )
        gym.ActionWrapper.__init__(self, env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise UnsupportedSpaceError(f"ActionNoise needs a 1-D Box action space, got {space}")
        n = space.shape[0]
        dims_t = noise_dims(env, n) if dims is None else tuple(int(d) for d in dims)
        if not dims_t or len(set(dims_t)) != len(dims_t) or any(d < 0 or d >= n for d in dims_t):
            raise InvalidArgument(f"dims must be distinct indices in [0, {n}), got {list(dims_t)}")
        sig = np.atleast_1d(np.asarray(sigma, dtype=np.float64))
        if sig.ndim != 1 or sig.size not in (1, len(dims_t)):
            raise InvalidArgument(f"sigma must be a scalar or have one value per dim ({len(dims_t)}), got {sig.tolist()}")
        if not np.all(np.isfinite(sig)) or np.any(sig < 0):
            raise InvalidArgument(f"sigma must be finite and >= 0, got {sig.tolist()}")
        self.dims: tuple[int, ...] = dims_t
        self.sigma: np.ndarray = np.broadcast_to(sig, (len(dims_t),)).copy()
        self._low = np.asarray(space.low, dtype=np.float64)
        self._high = np.asarray(space.high, dtype=np.float64)
        self._rng: np.random.Generator | None = None
        self._last_noise = np.zeros(n)
        self._last_exec = np.zeros(n)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), _NOISE_STREAM]))
        elif self._rng is None:
            self._rng = np.random.default_rng()
        return self.env.reset(seed=seed, options=options)

    def action(self, action: np.ndarray) -> np.ndarray:
        if self._rng is None:
            self._rng = np.random.default_rng()
        clean = np.asarray(action, dtype=np.float64)
        noise = np.zeros_like(clean)
        noise[list(self.dims)] = self._rng.normal(0.0, self.sigma)
        executed = np.clip(clean + noise, self._low, self._high)
        self._last_noise, self._last_exec = noise, executed
        return executed

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        info = dict(info)
        info["executed_action"] = self._last_exec.copy()
        info["action_noise"] = self._last_noise.copy()
        return obs, reward, terminated, truncated, info
