"""The rollout engine: a plan of streams of seeded episode jobs, run on a backend, with results
delivered to one consumer in the driver in a deterministic order.

A :class:`Stream` is a sequence of attempts ``make_job(0), make_job(1), ...`` and a target:
``count="attempts"`` takes the first ``target`` attempts (evaluation); ``count="successes"``
takes attempts until ``target`` of them succeeded (collection, augmentation: the kept episodes
are the first ``target`` successes of the stream's fixed attempt sequence, whatever ran where).
A plan is a list of streams; results are delivered stream by stream, attempt by attempt, to
``on_result`` - so a file written from them is the same for any backend and worker count, and a
killed run leaves a prefix of that order, from which ``Stream.start``/``already`` resume.

Jobs of later streams run ahead while earlier ones finish (buffered until their turn); the
number of attempts submitted for a ``successes`` stream follows its observed success rate, and
attempts beyond the one that completes a stream are discarded unseen.

An ``attempts`` stream with ``batch = k`` submits its attempts in groups of ``k`` consecutive
indices (``start, start+k, ...``; the last group holds what remains of the target), which a
worker steps in lock step with one batched policy call per step
(:func:`dq_rollouts.worker.run_group`). The groups are a function of the stream alone, so results
stay the same for any backend and worker count; an episode's result may differ between batch
sizes by the last bits of the policy's arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, Literal, TypeVar

from dq_errors import InvalidArgument
from dq_rollouts.backends import Backend
from dq_rollouts.jobs import EpisodeJob, Job, RenderJob, Result

__all__ = ["OnResult", "Stream", "StreamState", "run_streams"]

J = TypeVar("J", EpisodeJob, RenderJob)


@dataclass(frozen=True)
class Stream(Generic[J]):
    """``make_job(i)`` is attempt ``i``; ``start``/``already``: attempts done and successes kept
    before this run (resume); ``max_attempts``: give up after so many attempts (``None``: never)."""

    name: str
    make_job: Callable[[int], J]
    target: int
    count: Literal["attempts", "successes"] = "attempts"
    start: int = 0
    already: int = 0
    max_attempts: int | None = None
    batch: int = 1

    def __post_init__(self) -> None:
        if self.count not in ("attempts", "successes"):
            raise InvalidArgument(f"stream {self.name}: count must be 'attempts' or 'successes', got {self.count!r}")
        if isinstance(self.batch, bool) or not isinstance(self.batch, int) or self.batch < 1:
            raise InvalidArgument(f"stream {self.name}: batch must be a positive integer, got {self.batch!r}")
        if self.batch > 1 and self.count != "attempts":
            raise InvalidArgument(f"stream {self.name}: batch > 1 needs count='attempts' (a 'successes' stream's "
                                  "attempts depend on timing, so its groups would too)")
        if self.target < 0 or self.start < 0 or self.already < 0:
            raise InvalidArgument(f"stream {self.name}: target/start/already must be >= 0")


@dataclass
class StreamState:
    """Progress of one stream: ``attempts`` consumed (in order) and ``accepted`` (successes or attempts)."""

    stream: Stream
    attempts: int = 0
    accepted: int = 0
    next_index: int = 0
    in_flight: list[int] = field(default_factory=list)  # submitted attempt indices, in order
    finished: dict[int, Result] = field(default_factory=dict)
    successes_seen: int = 0

    def __post_init__(self) -> None:
        self.attempts = self.next_index = self.stream.start
        self.accepted = self.stream.already

    @property
    def complete(self) -> bool:
        s = self.stream
        return self.accepted >= s.target or (s.max_attempts is not None and self.attempts >= s.max_attempts)

    def wanted(self) -> bool:
        """Whether another attempt should be submitted now."""
        s = self.stream
        if self.complete or (s.max_attempts is not None and self.next_index >= s.max_attempts):
            return False
        missing = s.target - self.accepted
        pending = len(self.in_flight)
        if s.count == "attempts":
            return pending < missing
        done = self.attempts - s.start
        rate = (self.successes_seen + 1) / (done + 1)  # Laplace estimate of the success rate
        return pending * rate < missing


# Called with an EpisodeResult for an EpisodeJob, a RenderResult for a RenderJob.
OnResult = Callable[[Stream, Any], None]


def run_streams(streams: Sequence[Stream], backend: Backend, on_result: OnResult,
                *, on_progress: Callable[[list[StreamState]], None] | None = None) -> list[StreamState]:
    """Run ``streams`` on ``backend``; call ``on_result`` for each consumed attempt in canonical
    order (stream order, then attempt order; a ``successes`` stream's attempts up to the one that
    completes it). Returns the final state of each stream."""
    states = [StreamState(s) for s in streams]
    by_stream: dict[int, StreamState] = {}
    for i, st in enumerate(states):
        by_stream[i] = st
    order_pos = 0  # first stream not yet complete in delivery order

    def submit_more() -> None:
        in_flight = sum(_groups_in_flight(st) for st in states)
        while in_flight < backend.capacity:
            target = next((st for st in states if st.wanted()), None)
            if target is None:
                return
            k, jobs = target.stream.batch, []
            while not jobs or (target.wanted() and (target.next_index - target.stream.start) % k):
                i = target.next_index
                target.next_index += 1
                target.in_flight.append(i)
                jobs.append(_tagged(target.stream.make_job(i), states.index(target), i))
            backend.submit(jobs)
            in_flight += 1

    def consume() -> None:
        nonlocal order_pos
        while order_pos < len(states):
            st = states[order_pos]
            while not st.complete and st.in_flight and st.in_flight[0] in st.finished:
                i = st.in_flight.pop(0)
                res = st.finished.pop(i)
                st.attempts = i + 1
                if st.stream.count == "attempts" or res.success:
                    st.accepted += 1
                on_result(st.stream, res)
            if st.complete:
                st.in_flight.clear()
                st.finished.clear()
                order_pos += 1
                continue
            return

    def account(res: Result) -> None:
        st = by_stream[res.job.stream]
        if res.job.index not in st.in_flight:  # a stream completed meanwhile: discard
            return
        st.finished[res.job.index] = res
        if res.success:
            st.successes_seen += 1

    consume()
    while True:
        submit_more()
        if all(st.complete for st in states):
            break
        done = backend.wait()
        if not done:
            if not any(st.in_flight for st in states):
                break  # nothing wanted and nothing running: streams capped by max_attempts
            continue
        for res in done:
            account(res)
        consume()
        if on_progress is not None:
            on_progress(states)
    return states


def _groups_in_flight(st: StreamState) -> int:
    """Groups of ``st`` whose results have not all arrived (attempt ``i`` is in group
    ``(i - start) // batch``)."""
    k, start = st.stream.batch, st.stream.start
    return len({(i - start) // k for i in st.in_flight if i not in st.finished})


def _tagged(job: Job, stream: int, index: int) -> Job:
    if job.stream == stream and job.index == index:
        return job
    from dataclasses import replace

    return replace(job, stream=stream, index=index)

