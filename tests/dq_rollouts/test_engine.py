"""The engine's ordering and keeping rules, on a scripted backend (no simulator: the rule is the
unit here; the real backends run in test_evaluate / test_collect)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from dq_errors import InvalidArgument
from dq_rollouts.engine import Stream, run_streams
from dq_rollouts.jobs import EnvSpec, EpisodeJob, EpisodeResult, Job, Result

ENV = EnvSpec("DQ/Square-v0", 10)


class ShuffledBackend:
    """Finishes groups in a seeded random order; success is a fixed function of (stream, index)."""

    def __init__(self, capacity: int, seed: int) -> None:
        self.capacity = capacity
        self.rng = np.random.default_rng(seed)
        self.running: list[list[EpisodeJob]] = []
        self.submitted: list[tuple[int, int]] = []
        self.groups: list[list[tuple[int, int]]] = []

    def submit(self, jobs: Sequence[Job]) -> None:
        assert 0 < len(jobs) and len(self.running) < self.capacity
        assert all(isinstance(j, EpisodeJob) for j in jobs)
        self.running.append([j for j in jobs if isinstance(j, EpisodeJob)])
        self.submitted += [(j.stream, j.index) for j in jobs]
        self.groups.append([(j.stream, j.index) for j in jobs])

    def wait(self) -> list[Result]:
        if not self.running:
            return []
        k = int(self.rng.integers(1, len(self.running) + 1))
        idx = self.rng.permutation(len(self.running))[:k]
        done = [j for i in idx for j in self.running[i]]
        self.running = [g for i, g in enumerate(self.running) if i not in set(idx.tolist())]
        return [EpisodeResult(j, success=(j.index * 7 + j.stream) % 3 == 0, steps=j.index, max_stage=1) for j in done]

    def close(self) -> None:
        pass


def _job(i: int) -> EpisodeJob:
    return EpisodeJob(ENV, "random", reset_seed=i, policy_seed=i)


def _plan(start: int = 0, already: int = 0):
    return [Stream("a", _job, 4, "successes", start=start, already=already), Stream("b", _job, 5, "attempts"),
            Stream("c", _job, 3, "successes", max_attempts=6)]


@pytest.mark.parametrize("capacity,seed", [(1, 0), (2, 1), (5, 2)])
def test_attempt_groups_are_a_function_of_the_stream(capacity, seed):
    backend = ShuffledBackend(capacity, seed)
    got: list[int] = []
    run_streams([Stream("e", _job, 8, "attempts", start=1, batch=3)], backend, lambda s, r: got.append(r.job.index))
    assert got == list(range(1, 9))
    assert [[i for _, i in g] for g in backend.groups] == [[1, 2, 3], [4, 5, 6], [7, 8]]


def test_batches_need_an_attempts_stream():
    with pytest.raises(InvalidArgument, match="batch > 1 needs count='attempts'"):
        Stream("s", _job, 3, "successes", batch=2)
    with pytest.raises(InvalidArgument, match="batch must be a positive integer"):
        Stream("s", _job, 3, "attempts", batch=0)


@pytest.mark.parametrize("capacity,seed", [(1, 0), (3, 1), (8, 2), (8, 3)])
def test_delivery_order_and_keeping_do_not_depend_on_scheduling(capacity, seed):
    got: list[tuple[str, int, bool]] = []
    states = run_streams(_plan(), ShuffledBackend(capacity, seed), lambda s, r: got.append((s.name, r.job.index, r.success)))
    a = [(n, i, ok) for n, i, ok in got if n == "a"]
    # stream a: attempts in order up to its 4th success (success when 7 i % 3 == 0: i = 0, 3, 6, 9)
    assert [i for _, i, _ in a] == list(range(10)) and sum(ok for *_, ok in a) == 4
    assert [i for n, i, _ in got if n == "b"] == list(range(5))
    c = [(i, ok) for n, i, ok in got if n == "c"]  # successes when (7 i + 2) % 3 == 0: i = 1, 4 -> capped at 6
    assert [i for i, _ in c] == list(range(6)) and sum(ok for _, ok in c) == 2
    assert [n for n, *_ in got] == sorted(n for n, *_ in got)  # stream by stream
    assert [s.accepted for s in states] == [4, 5, 2] and states[2].complete


def test_resume_continues_after_the_consumed_prefix():
    got: list[int] = []
    run_streams(_plan(start=4, already=2)[:1], ShuffledBackend(4, 0), lambda s, r: got.append(r.job.index))
    assert got == [4, 5, 6, 7, 8, 9]


def test_bad_streams_and_jobs_refused():
    with pytest.raises(InvalidArgument, match="count"):
        Stream("x", _job, 1, "episodes")  # type: ignore[arg-type]
    with pytest.raises(InvalidArgument, match="sigma"):
        EpisodeJob(ENV, "random", 0, 0, sigma=-0.1)
    with pytest.raises(InvalidArgument, match="sigma"):
        EpisodeJob(ENV, "random", 0, 0, sigma=float("nan"))
    with pytest.raises(InvalidArgument, match="horizon"):
        EnvSpec("DQ/Square-v0", 0)
