"""Clean-label episode recording (the curation study, section 3.3: "a_t^clean is saved as the training label").

Composition order: ``RecordEpisodes`` goes **outermost**. With
``RecordEpisodes(ActionNoise(env))`` the recorder sees the action the agent passed in (the clean
label, stored as ``actions``) while the env inside is stepped with the noisy one, which the noise
wrapper reports in ``info["executed_action"]`` and the recorder stores as ``executed_actions``.
Put the other way round (``ActionNoise(RecordEpisodes(env))``) the recorder would store the noisy
action as the label.
"""

from __future__ import annotations

import json
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from dq_datasets.schema import EpisodeRecord, EpisodeSink
from dq_errors import DQError


class ResetNeededError(DQError, RuntimeError):
    """``step()`` before ``reset()`` (also a ``RuntimeError``, for callers that catch that)."""


__all__ = ["RecordEpisodes"]


def _spec_json(env: gym.Env) -> str | None:
    """The env spec with its wrapper stack (settings recorded by ``RecordConstructorArgs``)."""
    try:
        spec = env.spec
        return None if spec is None else spec.to_json()
    except (ValueError, TypeError, AttributeError):  # a wrapper with unserialisable settings
        return None


class RecordEpisodes(gym.Wrapper):
    """Record each episode and hand it, finished, to ``sink``.

    Args:
        env: the env to record, usually ``ActionNoise(gym.make(...))`` or a bare ``gym.make``.
        sink: where finished :class:`~dq_datasets.schema.EpisodeRecord` s go (a writer, or
            :class:`dq_wrappers.SuccessOnly` around one). ``None`` keeps them in ``self.episodes``.
        metadata: per-episode metadata stored with every episode (operator, tier, policy id, ...).
            ``reset(options={"episode_metadata": {...}})`` adds or overrides keys for one episode.
        record_states: store the flattened MuJoCo state (``info["state"]``) at each observation.
        record_model: store the model XML once per episode (needs ``unwrapped.get_model_xml``).

    An episode ends, and goes to the sink, when the env reports ``terminated`` or ``truncated``,
    when ``reset`` is called with steps recorded (the caller ended it early, as a scripted operator
    does a few steps after success), on :meth:`end_episode`, or on ``close``.
    ``dones`` follow robomimic's ``done_mode=2``: 1 where the task is successful after the
    transition, and at the last transition.

    Recorded per episode: ``obs``/``next_obs`` (every observation key), ``actions`` (the clean
    label), ``executed_actions`` (when a noise wrapper sits inside), ``rewards``, ``dones``,
    ``successes``, ``task_stages``, ``states``, the model XML, the reset seed, and metadata:
    ``reset_seed``, ``placement_seed``, ``env_spec`` (the wrapper stack as JSON, with noise
    settings), the caller's keys, ``success`` and ``max_task_stage``.
    """

    def __init__(
        self,
        env: gym.Env,
        sink: EpisodeSink | None = None,
        *,
        metadata: dict[str, Any] | None = None,
        record_states: bool = True,
        record_model: bool = True,
        on_episode: Callable[[EpisodeRecord, str | None], None] | None = None,
    ) -> None:
        super().__init__(env)
        self.sink = sink
        self.metadata = dict(metadata or {})
        json.dumps(self.metadata)  # fail now, not at the first write, on unserialisable metadata
        self.record_states = record_states
        self.record_model = record_model
        self.on_episode = on_episode
        self.episodes: list[EpisodeRecord] = []
        self.episode_names: list[str | None] = []
        self._buf: dict[str, Any] | None = None
        self._episode_meta: dict[str, Any] = {}

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.end_episode()
        options = dict(options or {})
        extra = options.pop("episode_metadata", None) or {}
        obs, info = self.env.reset(seed=seed, options=options or None)
        meta = {**self.metadata, **extra}
        meta["reset_seed"] = seed
        if "placement_seed" in info:
            meta["placement_seed"] = int(info["placement_seed"])
        spec = _spec_json(self.env)
        if spec is not None:
            meta["env_spec"] = spec
        json.dumps(meta)
        self._episode_meta = meta
        self._buf = {
            "obs": [obs], "actions": [], "executed": [], "rewards": [], "terminal": [],
            "successes": [], "stages": [], "states": [info.get("state")],
            "model": self._model_xml(), "seed": seed,
        }
        return obs, info

    def step(self, action: np.ndarray):
        if self._buf is None:
            raise ResetNeededError("RecordEpisodes: call reset() before step()")
        clean = np.array(action, dtype=np.float64, copy=True)
        obs, reward, terminated, truncated, info = self.env.step(action)
        b = self._buf
        b["actions"].append(clean)
        b["executed"].append(info.get("executed_action"))
        b["rewards"].append(float(reward))
        b["terminal"].append(bool(terminated or truncated))
        b["successes"].append(bool(info.get("is_success", False)))
        b["stages"].append(info.get("task_stage"))
        b["obs"].append(obs)
        b["states"].append(info.get("state"))
        if terminated or truncated:
            self.end_episode()
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        try:
            self.end_episode()
        finally:
            super().close()

    # ------------------------------------------------------------------ recording
    @property
    def env_args(self) -> dict[str, Any] | None:
        """robomimic ``env_args`` of the recorded env (for the writer's file header)."""
        fn: Callable[[], dict[str, Any]] | None = getattr(self.env.unwrapped, "env_metadata", None)
        return fn() if callable(fn) else None

    def end_episode(self) -> str | None:
        """Finish the current episode (if it has steps) and hand it to the sink."""
        b, self._buf = self._buf, None
        if b is None or not b["actions"]:
            return None
        record = self._to_record(b)
        name = self.sink.add_episode(record) if self.sink is not None else None
        if self.sink is None:
            self.episodes.append(record)
        self.episode_names.append(name)
        if self.on_episode is not None:
            self.on_episode(record, name)
        return name

    def _model_xml(self) -> str | None:
        fn: Callable[[], str] | None = getattr(self.env.unwrapped, "get_model_xml", None)
        return fn() if (self.record_model and callable(fn)) else None

    def _to_record(self, b: dict[str, Any]) -> EpisodeRecord:
        n = len(b["actions"])
        obs_list = b["obs"]
        obs = {k: np.stack([np.asarray(o[k]) for o in obs_list[:n]]) for k in obs_list[0]}
        next_obs = {k: np.stack([np.asarray(o[k]) for o in obs_list[1:]]) for k in obs_list[0]}
        successes = np.asarray(b["successes"], dtype=bool)
        dones = (successes | (np.arange(n) == n - 1)).astype(np.int64)
        states = None
        if self.record_states and all(s is not None for s in b["states"][:n]):
            states = np.stack([np.asarray(s, dtype=np.float64) for s in b["states"][:n]])
        executed = None
        if all(e is not None for e in b["executed"]):
            executed = np.stack([np.asarray(e, dtype=np.float64) for e in b["executed"]])
        stages = None
        if all(s is not None for s in b["stages"]):
            stages = np.asarray(b["stages"], dtype=np.int64)
        meta = dict(self._episode_meta)
        meta["success"] = bool(successes.any())
        if stages is not None:
            meta["max_task_stage"] = int(stages.max())
        return EpisodeRecord(
            obs=obs,
            next_obs=next_obs,
            actions=np.stack(b["actions"]),
            rewards=np.asarray(b["rewards"], dtype=np.float64),
            dones=dones,
            states=states,
            executed_actions=executed,
            successes=successes,
            task_stages=stages,
            model_file=b["model"],
            seed=b["seed"],
            metadata=meta,
        )
