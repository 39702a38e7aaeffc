"""One unit of collection work: run a block of attempts of one operator and record them.

Every attempt is a pure function of ``(dataset seed, operator position, attempt index)``: the
operator's personality, the reset seed (nut placement) and the operator's per-episode randomness
all derive from it through ``numpy.random.SeedSequence``. Which process runs an attempt, and what
ran before it in that process, does not matter (the env reset is deterministic), so a collection
is the same for any worker count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dq_datasets.schema import EpisodeRecord

__all__ = ["AttemptJob", "AttemptResult", "attempt_seed", "operator_seed", "recorder", "run_attempts"]

_OPERATOR_STREAM = 1
_ATTEMPT_STREAM = 2


def operator_seed(dataset_seed: int, position: int) -> int:
    return int(np.random.SeedSequence([dataset_seed, _OPERATOR_STREAM, position]).generate_state(1)[0])


def attempt_seed(dataset_seed: int, position: int, attempt: int) -> int:
    ss = np.random.SeedSequence([dataset_seed, _ATTEMPT_STREAM, position, attempt])
    return int(ss.generate_state(1)[0])


@dataclass(frozen=True)
class AttemptJob:
    env_id: str
    max_episode_steps: int
    dataset_seed: int
    position: int
    tier: str
    operator: str
    first_attempt: int
    n_attempts: int
    metadata: tuple[tuple[str, object], ...] = ()


@dataclass
class AttemptResult:
    attempt: int
    seed: int
    success: bool
    steps: int
    record: EpisodeRecord | None  # only for successful attempts


# One env per process, reused across jobs (creating one costs about a second).
_ENV_CACHE: dict[tuple[str, int], object] = {}


def recorder(env_id: str, horizon: int):
    import gymnasium as gym

    import dq_envs  # noqa: F401
    from dq_wrappers import RecordEpisodes

    key = (env_id, horizon)
    if key not in _ENV_CACHE:
        _ENV_CACHE[key] = RecordEpisodes(gym.make(env_id, max_episode_steps=horizon))
    return _ENV_CACHE[key]


def run_attempts(job: AttemptJob) -> list[AttemptResult]:
    """Run ``job.n_attempts`` attempts; return records of the successful ones only."""
    from dq_envs.operators import SquareExpert, sample_operator

    rec = recorder(job.env_id, job.max_episode_steps)
    index = int(job.operator.rsplit("_", 1)[1])  # <tier>_operator_<index>: style stratum
    profile = sample_operator(job.tier, operator_seed(job.dataset_seed, job.position), index)
    results = []
    for attempt in range(job.first_attempt, job.first_attempt + job.n_attempts):
        seed = attempt_seed(job.dataset_seed, job.position, attempt)
        meta = {**dict(job.metadata), "operator": job.operator, "tier": job.tier, "attempt": attempt}
        rec.reset(seed=seed, options={"episode_metadata": meta})
        expert = SquareExpert(rec.unwrapped.robosuite_env, profile, np.random.default_rng([seed, 7]))
        steps, info, done = 0, {}, False
        while not done:
            _, _, terminated, truncated, info = rec.step(expert.act())
            steps += 1
            done = terminated or truncated or expert.done
        rec.end_episode()  # a no-op if the horizon already ended it
        record = rec.episodes.pop()
        rec.episodes.clear()
        success = bool(info.get("is_success", False))  # success at the end, not a passing touch
        if success:
            record.metadata["grasp_attempts"] = int(expert.grasp_attempts)
        results.append(AttemptResult(attempt, seed, success, steps, record if success else None))
    return results
