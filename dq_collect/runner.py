"""Deterministic, resumable, parallel collection of a recipe into a robomimic HDF5 file, on the
rollout engine (:mod:`dq_rollouts`).

Each operator of the recipe is one engine stream: its fixed attempt sequence
(:mod:`dq_collect.episodes`), of which the first ``N`` successes are kept. The engine delivers
attempts operator by operator, in attempt order, to the single writer here, so the file is the
same for any ``workers`` and backend (attempts run ahead and beyond an operator's ``N``-th
success are discarded).

Resuming: the writer appends whole episodes and flushes each, so an interrupted file holds a
prefix of that order. Rerunning the same command reads which attempts each operator has used
and continues after the last one; the recipe fingerprint and seed stored with every demo must
match, or it refuses before any work.

``keep_failures``: failed attempts are written too (demo attribute ``success=False``, filter key
``failed``), in their place in the order; the tier, operator, ``train``/``valid`` and percent
keys hold successful demos only.
"""

from __future__ import annotations

import json
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from dq_collect.episodes import attempt_jobs
from dq_collect.masks import collection_masks
from dq_collect.recipe import Recipe
from dq_datasets.hdf5 import RobomimicWriter
from dq_datasets.protocol import open_reader
from dq_errors import InvalidArgument
from dq_rollouts.backends import running
from dq_rollouts.engine import Stream, run_streams
from dq_rollouts.jobs import EpisodeResult
from dq_rollouts.settings import RunSettings

__all__ = ["FAILED_KEY", "CollectionSummary", "OperatorStats", "collect"]

FAILED_KEY = "failed"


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
    failed_written: int = 0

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


@dataclass
class _FileState:
    stats: dict[str, OperatorStats]
    names: dict[str, list[str]]  # successful demos per operator
    failed: list[str]


def _resume_state(path: Path, recipe: Recipe, seed: int) -> _FileState:
    """Per operator: kept demos, attempts used and demo names, from an existing file."""
    state = _FileState({s.name: OperatorStats(s.name, s.tier) for s in recipe.operators}, defaultdict(list), [])
    if not path.exists():
        return state
    with open_reader(path) as r:
        for demo in r.demos():
            m = r.metadata(demo)
            if m.get("preset_fingerprint") != recipe.fingerprint() or m.get("dataset_seed") != seed:
                raise InvalidArgument(
                    f"{path}: demo {demo} was collected with another recipe or seed "
                    f"({m.get('preset')!r}, seed {m.get('dataset_seed')!r}); use another --out"
                )
            st = state.stats[m["operator"]]
            st.attempts = max(st.attempts, int(m["attempt"]) + 1)
            if m.get("success") is False:
                state.failed.append(demo)
                continue
            st.kept += 1
            st.kept_steps += r.num_samples(demo)
            state.names[st.operator].append(demo)
    return state


def collect(
    recipe: Recipe,
    out: str | Path,
    *,
    seed: int = 0,
    workers: int = 1,
    progress: Progress | None = None,
    keep_failures: bool = False,
    ray: str | None = None,
) -> CollectionSummary:
    """Collect ``recipe`` into ``out`` (created, or continued when it holds a prefix of it).

    ``workers=1`` runs in this process; more starts that many worker processes; ``ray``
    (``"auto"`` or an address) runs the attempts as Ray tasks on that cluster. ``seed``,
    ``workers`` and ``ray`` are checked as :class:`~dq_rollouts.settings.RunSettings`, with the
    recipe's env and horizon.
    """
    out = Path(out)
    run = RunSettings(seed=seed, workers=workers, ray=ray, env_id=recipe.env_id, horizon=recipe.max_episode_steps)
    t0 = time.perf_counter()
    state = _resume_state(out, recipe, seed)
    summary = CollectionSummary(recipe.name, seed, str(out), list(state.stats.values()))
    summary.resumed_demos = summary.kept
    meta = (("preset", recipe.name), ("preset_fingerprint", recipe.fingerprint()), ("dataset_seed", seed))
    record = "all" if keep_failures else "success"
    streams = [
        Stream(slot.name, attempt_jobs(recipe, slot, seed, meta, record), recipe.episodes_per_operator,
               "successes", start=state.stats[slot.name].attempts, already=state.stats[slot.name].kept)
        for slot in recipe.operators
    ]
    specs = sorted({s.make_job(0).policy for s in streams})
    out.parent.mkdir(parents=True, exist_ok=True)
    env_args = None
    if not out.exists():
        from dq_rollouts.worker import env_args as recorded_env_args

        env_args = recorded_env_args(run.env_for(None, None))
    with RobomimicWriter(out, env_args, mode="a" if out.exists() else "x") as writer:
        def on_result(stream: Stream, res: EpisodeResult) -> None:
            st = state.stats[stream.name]
            st.attempts = res.job.index + 1
            summary.sim_steps += res.steps
            if res.record is not None:
                res.record.metadata["attempts"] = res.job.index + 1  # attempts this operator had made
                if not res.success:
                    res.record.metadata["success"] = False  # judged at the end, as for kept demos
                name = writer.add_episode(res.record)
                if res.success:
                    state.names[st.operator].append(name)
                    st.kept += 1
                    st.kept_steps += res.steps
                else:
                    state.failed.append(name)
                    summary.failed_written += 1
            if progress is not None:
                progress(summary)

        if any(s.already < s.target for s in streams):
            with running(run.backend(specs=specs)) as backend:
                run_streams(streams, backend, on_result)
        masks = collection_masks(recipe, state.names, seed)
        if state.failed:
            masks[FAILED_KEY] = sorted(state.failed, key=lambda n: int(n[5:]))
        for key, demo_names in masks.items():
            writer.write_mask(key, demo_names, overwrite=True)
        writer.set_data_attr("dq_collection", summary.to_json())  # a summary for `dq info`
    summary.wall_s = time.perf_counter() - t0
    return summary
