"""Deterministic, resumable, parallel collection of a recipe into a robomimic HDF5 file.

Determinism: operator ``o`` keeps the first ``N`` successful attempts of its fixed attempt
sequence (:mod:`dq_collect.episodes`), and demos are written operator by operator in that order.
Workers run blocks of attempts ahead of time; results are reordered before writing, so the file
is the same for any ``workers`` (blocks beyond an operator's ``N``-th success are discarded).

Resuming: the writer appends whole episodes and flushes each, so an interrupted file holds a
prefix of that order. Rerunning the same command reads which attempts each operator has kept
and continues after the last one; the recipe fingerprint and seed stored with every demo must
match, or it refuses.
"""

from __future__ import annotations

import json
import time
from collections import defaultdict
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Callable

import h5py
import numpy as np

from dq_collect.episodes import AttemptJob, AttemptResult, run_attempts
from dq_collect.masks import collection_masks
from dq_collect.recipe import OperatorSlot, Recipe
from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter

__all__ = ["collect", "CollectionSummary", "OperatorStats", "BLOCK"]

BLOCK = 4  # at most this many attempts per job (results do not depend on how work is batched)


@dataclass
class OperatorStats:
    operator: str
    tier: str
    kept: int = 0
    attempts: int = 0
    kept_steps: int = 0

    @property
    def discarded(self) -> int:
        return self.attempts - self.kept

    @property
    def success_rate(self) -> float:
        return self.kept / self.attempts if self.attempts else float("nan")

    @property
    def mean_length(self) -> float:
        return self.kept_steps / self.kept if self.kept else float("nan")


@dataclass
class CollectionSummary:
    recipe: str
    seed: int
    path: str
    operators: list[OperatorStats] = field(default_factory=list)
    resumed_demos: int = 0
    wall_s: float = 0.0
    sim_steps: int = 0

    @property
    def kept(self) -> int:
        return sum(o.kept for o in self.operators)

    @property
    def attempts(self) -> int:
        return sum(o.attempts for o in self.operators)

    def to_json(self) -> str:
        ops = [{**vars(o), "discarded": o.discarded} for o in self.operators]
        return json.dumps({"recipe": self.recipe, "seed": self.seed, "operators": ops,
                           "kept": self.kept, "attempts": self.attempts})


Progress = Callable[[CollectionSummary], None]


def _resume_state(
    path: Path, recipe: Recipe, seed: int
) -> tuple[dict[str, OperatorStats], dict[str, list[str]]]:
    """Per operator: kept demos, attempts used and demo names, from an existing file."""
    stats = {s.name: OperatorStats(s.name, s.tier) for s in recipe.operators}
    names: dict[str, list[str]] = defaultdict(list)
    if not path.exists():
        return stats, names
    with RobomimicReader(path) as r:
        for demo in r.demos():
            m = r.metadata(demo)
            if m.get("preset_fingerprint") != recipe.fingerprint() or m.get("dataset_seed") != seed:
                raise ValueError(
                    f"{path}: demo {demo} was collected with another recipe or seed "
                    f"({m.get('preset')!r}, seed {m.get('dataset_seed')!r}); use another --out"
                )
            st = stats[m["operator"]]
            st.kept += 1
            st.attempts = max(st.attempts, int(m["attempt"]) + 1)
            st.kept_steps += r.num_samples(demo)
            names[st.operator].append(demo)
    return stats, names


def collect(
    recipe: Recipe,
    out: str | Path,
    *,
    seed: int = 0,
    workers: int = 1,
    progress: Progress | None = None,
) -> CollectionSummary:
    """Collect ``recipe`` into ``out`` (created, or continued when it holds a prefix of it).

    ``workers=1`` runs in this process; more starts that many worker processes.
    """
    out = Path(out)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    t0 = time.perf_counter()
    stats, names = _resume_state(out, recipe, seed)
    summary = CollectionSummary(recipe.name, seed, str(out), list(stats.values()))
    summary.resumed_demos = summary.kept
    meta = (("preset", recipe.name), ("preset_fingerprint", recipe.fingerprint()), ("dataset_seed", seed))
    todo = [s for s in recipe.operators if stats[s.name].kept < recipe.episodes_per_operator]
    out.parent.mkdir(parents=True, exist_ok=True)
    env_args = None
    if not out.exists():
        from dq_collect.episodes import recorder

        env_args = recorder(recipe.env_id, recipe.max_episode_steps).env_args
    with RobomimicWriter(out, env_args, mode="a" if out.exists() else "x") as writer:
        if todo:
            sched = _Scheduler(recipe, seed, meta, todo, stats)
            _run(sched, writer, names, workers, summary, progress)
        for key, demo_names in collection_masks(recipe, names, seed).items():
            writer.write_mask(key, demo_names, overwrite=True)
    with h5py.File(out, "a") as f:  # a summary for `dq info`: one attribute write
        f["data"].attrs["dq_collection"] = summary.to_json()
    summary.wall_s = time.perf_counter() - t0
    return summary


class _Scheduler:
    """Which attempt blocks to run next, and in which order their results are consumed."""

    def __init__(self, recipe: Recipe, seed: int, meta: tuple, todo: list[OperatorSlot],
                 stats: dict[str, OperatorStats]) -> None:
        self.recipe, self.seed, self.meta, self.stats = recipe, seed, meta, stats
        self.order = list(todo)  # operators in write order
        self.next_first = {s.name: stats[s.name].attempts for s in todo}  # next attempt to submit
        self.queue: dict[str, list[int]] = {s.name: [] for s in todo}  # submitted block starts
        self.sizes: dict[tuple[str, int], int] = {}
        self.results: dict[tuple[str, int], list[AttemptResult]] = {}
        self.pending: dict[str, list[AttemptResult]] = defaultdict(list)  # kept, not yet written

    def open_ops(self) -> list[OperatorSlot]:
        return [s for s in self.order if self.stats[s.name].kept < self.recipe.episodes_per_operator]

    def next_job(self) -> AttemptJob | None:
        """The next block: for the first operator (in write order) whose blocks in flight are not
        expected to cover its missing demos, so the file fills operator by operator."""
        for slot in self.open_ops():
            st = self.stats[slot.name]
            kept = st.kept + len(self.pending[slot.name])
            missing = self.recipe.episodes_per_operator - kept
            in_flight = sum(self.sizes[(slot.name, f)] for f in self.queue[slot.name])
            rate = (kept + 1) / (st.attempts + 1)  # Laplace estimate of the success rate
            if in_flight * rate >= missing:
                continue
            # Block sizes only batch the work: the kept attempts are the first N successes of the
            # operator's attempt sequence whatever the blocks, so sizing them by need is safe.
            n = max(1, min(BLOCK, int(np.ceil((missing - in_flight * rate) / rate))))
            first = self.next_first[slot.name]
            self.next_first[slot.name] += n
            self.queue[slot.name].append(first)
            self.sizes[(slot.name, first)] = n
            return AttemptJob(self.recipe.env_id, self.recipe.max_episode_steps, self.seed,
                              slot.position, slot.tier, slot.name, first, n, self.meta)
        return None

    def deliver(self, job: AttemptJob, results: list[AttemptResult]) -> None:
        """Take a finished block; consume this operator's blocks that are now complete, in order."""
        name = job.operator
        self.results[(name, job.first_attempt)] = results
        st, need = self.stats[name], self.recipe.episodes_per_operator
        while self.queue[name] and (name, self.queue[name][0]) in self.results:
            block = self.results.pop((name, self.queue[name].pop(0)))
            for r in block:
                if st.kept + len(self.pending[name]) >= need:
                    break
                st.attempts = r.attempt + 1
                if r.success:
                    self.pending[name].append(r)
        if st.kept + len(self.pending[name]) >= need:
            for first in self.queue[name]:  # later blocks of this operator are discarded
                self.results.pop((name, first), None)
            self.queue[name].clear()

    def writable(self) -> list[tuple[OperatorStats, AttemptResult]]:
        """Kept attempts that may be written now: the first open operator's, then the next one's
        once the first is complete, and so on (the canonical order)."""
        out = []
        for slot in self.order:
            st = self.stats[slot.name]
            out.extend((st, r) for r in self.pending.pop(slot.name, []))
            if st.kept + sum(1 for s, _ in out if s is st) < self.recipe.episodes_per_operator:
                break
        return out


def _run(sched: _Scheduler, writer: RobomimicWriter, names: dict[str, list[str]], workers: int,
         summary: CollectionSummary, progress: Progress | None) -> None:
    def write_ready() -> None:
        for st, r in sched.writable():
            r.record.metadata["attempts"] = r.attempt + 1  # attempts this operator had made
            names[st.operator].append(writer.add_episode(r.record))
            st.kept += 1
            st.kept_steps += r.steps
        if progress is not None:
            progress(summary)

    def account(results: list[AttemptResult]) -> None:
        summary.sim_steps += sum(r.steps for r in results)

    if workers == 1:
        while (j := sched.next_job()) is not None:
            res = run_attempts(j)
            account(res)
            sched.deliver(j, res)
            write_ready()
        return
    ctx = get_context("spawn")  # no MuJoCo or HDF5 state crosses into workers
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        running: dict[Future, AttemptJob] = {}
        while True:
            while len(running) < 2 * workers and (j := sched.next_job()) is not None:
                running[pool.submit(run_attempts, j)] = j
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                j = running.pop(fut)
                res = fut.result()
                account(res)
                if j.first_attempt in sched.queue[j.operator]:
                    sched.deliver(j, res)
            write_ready()
