"""The real cell runner: train with :mod:`dq_policies`, evaluate with :mod:`dq_rollouts`.

Both packages are imported inside the functions that use them, so the study's config checks,
grid and analysis work without them. Every name this module calls of them is in the block
marked ``# --- dq_policies / dq_rollouts calls``, so reconciling with their APIs is one place:

* ``dq_policies.config.load_config(path) -> PolicyConfig`` (nested frozen dataclasses; the
  loader is configurable: ``PolicyRunner(config_loader="module:function")``);
* ``dq_policies.trainer.train(view, config, *, seed, out_dir, device, evaluator, resume, progress)
  -> TrainResult`` with ``TrainResult.best`` (the evaluator's dict at the best checkpoint plus
  ``epoch``, or None), ``.best_checkpoint`` (path or None), ``.log`` (the JSON-lines log),
  ``.train_loss`` (last epoch's; NaN fails the cell) and ``.epochs``;
* ``dq_rollouts.make_evaluator(episodes, *, seed, horizon) -> (policy, epoch) -> dict`` with at
  least ``success_rate``, ``mean_stage``, ``episodes`` (a count or the per-episode list);
* ``dq_rollouts.evaluate(checkpoint_path, dq_rollouts.EvalOptions(episodes, seed, horizon,
  workers)).to_dict()`` (only for ``evaluation.final_episodes > 0``).
* ``dq_policies.snapshots.prune_snapshots(run_dir) -> PruneResult`` (``PolicyRunner(prune_snapshots=True)``).
* ``dq_policies.train_state.read_train_state_info(path)`` (a training folder's epoch, config,
  seed and data hash: the dry run's progress, adoption).

Reported success (the curation study sec. 4.3): the best checkpoint's rollout success, the checkpoint
chosen by rollout success during training. With ``final_episodes > 0`` the best checkpoint is
also rolled out on fresh seeds (``seed + FINAL_SEED_OFFSET`` on) and that unbiased number is
reported instead; the in-training best stays in ``details["best_during_training"]``.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dq_errors import InvalidArgument
from dq_study.cells import CellResult, CellTask
from dq_study.config import ArchitectureSpec, Problem, StudyConfig, flatten

__all__ = ["FINAL_SEED_OFFSET", "OverrideError", "PolicyRunner", "apply_overrides"]

FINAL_SEED_OFFSET = 1_000_000  # final evaluation seeds never meet the in-training ones


class OverrideError(InvalidArgument):
    """An override that does not fit the config; ``key`` is its dotted name (``optim.lr``)."""

    def __init__(self, key: str, message: str) -> None:
        self.key, self.message = key, message
        super().__init__(f"override {key!r}: {message}")

    def __reduce__(self) -> tuple[Any, ...]:  # pickles (grid workers) with both arguments
        return (type(self), (self.key, self.message))


def apply_overrides(obj: Any, overrides: tuple[tuple[str, Any], ...] | dict[str, Any]) -> Any:
    """``obj`` with dotted fields replaced, through nested frozen dataclasses and dicts.

    A list replaces a tuple as a tuple; an int may replace a float. An unknown field, or a
    value of another type, raises :class:`OverrideError` (an :class:`~dq_errors.InvalidArgument`) naming the field.

    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class Opt: lr: float = 1e-4; dims: tuple = (64, 128)
    >>> @dataclass(frozen=True)
    ... class Cfg: epochs: int = 10; optim: Opt = Opt()
    >>> apply_overrides(Cfg(), {"epochs": 2, "optim.lr": 1, "optim.dims": [8, 16]})
    Cfg(epochs=2, optim=Opt(lr=1, dims=(8, 16)))
    """
    items = overrides.items() if isinstance(overrides, dict) else overrides
    for dotted, value in items:
        obj = _replace(obj, dotted.split("."), value, dotted)
    return obj


def _replace(obj: Any, parts: list[str], value: Any, dotted: str) -> Any:
    head, rest = parts[0], parts[1:]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        names = [f.name for f in dataclasses.fields(obj)]
        if head not in names:
            raise OverrideError(dotted, f"{type(obj).__name__} has no field {head!r}; fields: {', '.join(names)}")
        current = getattr(obj, head)
        new = _replace(current, rest, value, dotted) if rest else _coerce(current, value, dotted)
        return dataclasses.replace(obj, **{head: new})
    if isinstance(obj, dict):
        if head not in obj:
            raise OverrideError(dotted, f"no key {head!r}; keys: {', '.join(map(str, obj))}")
        return {**obj, head: _replace(obj[head], rest, value, dotted) if rest else _coerce(obj[head], value, dotted)}
    raise OverrideError(dotted, f"{head!r} is inside a {type(obj).__name__}, not a config table")


def _coerce(current: Any, value: Any, dotted: str) -> Any:
    if isinstance(current, tuple) and isinstance(value, list):
        return tuple(value)
    if current is None or isinstance(value, type(current)):
        return value
    if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        return value
    raise OverrideError(dotted, f"expected {type(current).__name__} like {current!r}, got {value!r}")


def _import(ref: str) -> Callable[..., Any]:
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class PolicyRunner:
    """Trains and evaluates cells in the process it runs in (a grid worker or a Ray task)."""

    device: str = "cpu"
    threads: int | None = None  # torch threads per cell (None: torch's default)
    config_loader: str = "dq_policies.config:load_config"  # "module:function", called with the config path
    prune_snapshots: bool = False  # a done cell keeps only its evaluation epochs' snapshots (see prune)

    # --- dq_policies / dq_rollouts calls ---------------------------------------------------
    def load(self, arch: ArchitectureSpec) -> Any:
        return apply_overrides(_import(self.config_loader)(arch.config_path), arch.overrides)

    def _train(self, task: CellTask, config: Any, evaluator: Callable[..., dict]) -> Any:
        from dq_policies.trainer import train

        return train(task.view, config, seed=task.spec.seed, out_dir=task.workdir / "train",
                     device=self.device, evaluator=evaluator, resume=True, progress=False)

    def _evaluator(self, task: CellTask) -> Callable[..., dict]:
        import dq_rollouts

        ev = task.evaluation
        return dq_rollouts.make_evaluator(ev.episodes, seed=ev.seed, horizon=ev.horizon)

    def _final_evaluation(self, task: CellTask, run_dir: Path, best: dict[str, Any] | None) -> dict[str, Any]:
        """The chosen checkpoint on fresh episodes (``selection.json`` in the training folder)."""
        import dq_rollouts
        from dq_rollouts.selection import final_evaluation

        ev = task.evaluation
        opts = dq_rollouts.EvalOptions(episodes=ev.final_episodes, seed=ev.seed + FINAL_SEED_OFFSET,
                                       horizon=ev.horizon, workers=ev.workers)
        return final_evaluation(run_dir, best, selection_seed=ev.seed, options=opts)["final"]

    def adoption_matcher(self, run_dir: Path) -> Callable[[CellTask], str | None]:
        """Reads training folder ``run_dir`` (e.g. from ``dq train``) once; the returned function
        says why the run is not a cell's training, or None when it is: the same training config,
        seed, device and training data."""
        from dq_policies.config import config_from_dict
        from dq_policies.data import content_digest
        from dq_policies.snapshots import STATE
        from dq_policies.train_state import read_train_state_info
        from dq_policies.trainer import resolve_device

        info = read_train_state_info(run_dir / STATE)
        theirs = config_from_dict(info["config"])
        device, want = _run_device(run_dir / "log.jsonl"), resolve_device(self.device).type
        configs: dict[str, Any] = {}

        def problem(task: CellTask) -> str | None:
            name = task.spec.architecture
            if name not in configs:
                configs[name] = self.load(task.architecture)
            config = configs[name]
            if not theirs.trains_as(config):
                a, b = flatten(info["config"]), flatten(json.loads(json.dumps(config.to_dict())))
                diff = [f"{k} {a.get(k)!r} (the cell's {b.get(k)!r})" for k in sorted(set(a) | set(b))
                        if a.get(k) != b.get(k) and k != "train.eval_episodes"]
                return "another training config: " + ", ".join(diff[:3] or ["fields differ"])
            if info.get("seed") != task.spec.seed:
                return f"training seed {info.get('seed')} (the cell's {task.spec.seed})"
            if device is not None and device.split(":")[0] != want:
                return f"trained on {device} (the study trains on {want})"
            if info.get("content_sha256") != content_digest(task.view, config, task.spec.seed):
                return "other training data (its training windows' content hash differs)"
            return None

        return problem

    def adopt(self, task: CellTask, run_dir: Path) -> dict[str, Any]:
        """Copy ``run_dir`` in as the cell's training; its evaluations are redone when it runs."""
        from dq_policies.run_copy import copy_run_for_evaluation

        task.workdir.mkdir(parents=True, exist_ok=True)
        return copy_run_for_evaluation(run_dir, task.workdir / "train")

    def _adopted_from(self, task: CellTask) -> str | None:
        """The folder the cell's training was adopted from, or None when the study trained it."""
        from dq_policies.run_copy import COPY_RECORD

        copied = task.workdir / "train" / COPY_RECORD
        return json.loads(copied.read_text())["source"] if copied.is_file() else None

    def progress(self, task: CellTask) -> str | None:
        """How far the cell's training got (``epoch 260 of 500``), or None before its first epoch."""
        from dq_policies.snapshots import STATE
        from dq_policies.train_state import read_train_state_info

        state = task.workdir / "train" / STATE
        if not state.is_file():
            return None
        info = read_train_state_info(state)
        return f"epoch {info['epoch']} of {info['config']['train']['epochs']}"

    def prune(self, task: CellTask) -> Any:
        """Delete the cell's training snapshots other than its evaluation epochs' and the last
        planned one (``best``, ``last`` and the resumable state stay): a
        ``dq_policies.snapshots.PruneResult``, or None when the cell has no training folder."""
        from dq_policies.snapshots import STATE, prune_snapshots

        train = task.workdir / "train"
        return prune_snapshots(train) if (train / STATE).is_file() else None
    # -----------------------------------------------------------------------------------------

    def check(self, config: StudyConfig) -> list[Problem]:
        problems = []
        for name, arch in config.architectures.items():
            try:
                self.load(arch)
            except InvalidArgument as exc:
                field = exc.key if isinstance(exc, OverrideError) else ""
                path = ("architectures", name, "overrides", *field.split(".")) if field else ("architectures", name, "config")
                problems.append(config.problem(path, str(exc)))
            except Exception as exc:  # noqa: BLE001 - the loader's own errors (missing package, bad TOML)
                problems.append(config.problem(("architectures", name, "config"), f"cannot load: {type(exc).__name__}: {exc}"))
        return problems

    def run(self, task: CellTask) -> CellResult:
        if self.threads:
            import torch

            torch.set_num_threads(self.threads)
        ev = task.evaluation
        config = self.load(task.architecture)
        t0 = time.perf_counter()
        result = self._train(task, config, self._evaluator(task))
        train_s = time.perf_counter() - t0
        if not math.isfinite(float(result.train_loss)):
            return CellResult.failed(f"training loss is {result.train_loss} after epoch {result.epochs}",
                                     train_s=train_s)
        best = result.best
        checkpoint = result.best_checkpoint
        best_epoch = None if best is None or best.get("epoch") is None else int(best["epoch"])
        details: dict[str, Any] = {"best_checkpoint": None if checkpoint is None else str(checkpoint),
                                   "device": self.device}
        source = self._adopted_from(task)
        if source is not None:
            details["adopted_from"] = source
        log = Path(result.log)
        log_rel = str(log.relative_to(task.workdir)) if log.is_relative_to(task.workdir) else str(log)
        eval_s = 0.0
        if ev.final_episodes > 0 and checkpoint is not None:
            details["best_during_training"] = _plain(best)
            t1 = time.perf_counter()
            best = self._final_evaluation(task, Path(checkpoint).parent, best)
            eval_s = time.perf_counter() - t1
        if best is None:
            return CellResult.failed("training made no rollout evaluation (set train.eval_every in the "
                                     "training config so that it evaluates at least once)", **details)
        sr = float(best["success_rate"])
        if not math.isfinite(sr):
            return CellResult.failed(f"evaluation returned success rate {sr}", **details)
        if self.prune_snapshots:
            pruned = self.prune(task)
            details["snapshots_pruned"] = 0 if pruned is None else len(pruned.removed)
        return CellResult(
            status="done", success_rate=sr, mean_stage=_float(best.get("mean_stage")),
            episodes=_count(best.get("episodes"), ev.final_episodes or ev.episodes), best_epoch=best_epoch,
            train_s=train_s, eval_s=eval_s, log=log_rel, details=details,
        )


def _run_device(log: Path) -> str | None:
    """The device of a training log's first ``start`` record."""
    if not log.is_file():
        return None
    for line in log.read_text().splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if isinstance(rec, dict) and rec.get("event") == "start":
            return str(rec.get("device"))
    return None


def _count(episodes: Any, default: int) -> int:
    """The evaluator's ``episodes``: a count, or the per-episode results."""
    if episodes is None:
        return default
    return int(episodes) if isinstance(episodes, (int, float)) else len(episodes)


def _float(v: Any) -> float | None:
    return None if v is None else float(v)


def _plain(d: Any) -> Any:
    if d is None:
        return None
    return {k: v for k, v in dict(d).items() if isinstance(v, (int, float, str, bool, type(None)))}
