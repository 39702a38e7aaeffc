"""Import the finished cells of another run of a study from its ``results.json``.

A study run elsewhere (another machine, a cluster, an earlier sitting whose folder is gone)
publishes ``results.json``. Its finished cells join this study's grid when their keys equal
keys planned here: a key (:mod:`dq_study.identity`) is the content of the selected demos, the
training config, seed, repeat, evaluation settings and device, so an equal key is the same
experiment, and its result is taken as this grid's record of the cell. Anything else (a cell
whose data, config or evaluation differ, a failed cell) is not imported and runs here.

The record keeps what ``results.json`` holds of the cell: its result, the loss curve and the
cost split (stored in the record's ``details``, as the training log is not part of the file),
and where it came from (``details["imported_from"]``). Imported cells have no training folder:
their policies are not here to evaluate again. Cells done here are never replaced, and a cell
another driver is running is left to it. Usage: ``import_results(plan.grid, path)`` after
:func:`dq_study.study.prepare`, or ``dq study CONFIG --import-results PATH``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dq_errors import InvalidArgument, UnreadableInput
from dq_study.cells import CellResult

if TYPE_CHECKING:
    from dq_study.grid import CellTask, Grid

__all__ = ["ImportSummary", "ResultsFileError", "import_results"]

CURVE_FIELDS = ("epoch", "train_loss", "valid_loss", "success_rate")


class ResultsFileError(UnreadableInput, InvalidArgument):
    """A ``results.json`` given to import is unreadable or has a malformed cell row."""


@dataclass
class ImportSummary:
    source: Path
    imported: list[str] = field(default_factory=list)  # cell names recorded from the file
    already_done: list[str] = field(default_factory=list)  # done here: kept
    running_here: list[str] = field(default_factory=list)  # another driver holds the cell's lock
    unmatched: int = 0  # finished cells of the file whose key no cell planned here has
    other_data: int = 0  # of those: the file says what its demos were, and they differ from this study's
    not_done: int = 0  # failed cells of the file (they run here)

    def line(self, dry_run: bool = False) -> str:
        verb = "would import" if dry_run else "imported"
        parts = [f"{verb} {len(self.imported)} cell(s) from {self.source}"]
        if self.already_done:
            parts.append(f"{len(self.already_done)} already done here")
        if self.running_here:
            parts.append(f"{len(self.running_here)} running here")
        if self.unmatched:
            why = (f"{self.other_data} trained on other demos (content digests differ: the data here were "
                   "made elsewhere or changed)" if self.other_data else "")
            rest = self.unmatched - self.other_data
            if rest:
                why += ("; " if why else "") + f"{rest} with another training config, seed, evaluation, device or data"
            parts.append(f"{self.unmatched} match no cell of this study: {why}")
        if self.not_done:
            parts.append(f"{self.not_done} not finished there")
        return parts[0] + (f" ({'; '.join(parts[1:])})" if len(parts) > 1 else "")


def _load(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise ResultsFileError(f"{path}: cannot read: {exc}") from None
    except ValueError as exc:
        raise ResultsFileError(f"{path}: not JSON: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("cells"), list):
        raise ResultsFileError(f"{path}: not a study's results.json (no 'cells' list)")
    for name in ("costs", "curves"):
        if not isinstance(doc.get(name, []), list):
            raise ResultsFileError(f"{path}: field {name!r} is not a list")
    return doc


def _number(path: Path, row: dict[str, Any], name: str, *, optional: bool = False) -> float | None:
    v = row.get(name)
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        cell = f"{row.get('condition')}/{row.get('architecture')}/seed{row.get('seed')}"
        raise ResultsFileError(f"{path}: cell {cell} (key {str(row.get('key'))[:12]}): field {name!r} is {v!r}, "
                               "not a finite number")
    return float(v)


def _spec_of(row: dict[str, Any]) -> tuple[Any, ...]:
    return tuple(row.get(k) for k in ("condition", "architecture", "seed", "selection_seed", "repeat"))


def _result(path: Path, row: dict[str, Any], cost: dict[str, Any] | None,
            curve: list[dict[str, Any]], generated: Any) -> CellResult:
    success = _number(path, row, "success_rate")
    if success is None or not 0.0 <= success <= 1.0:
        raise ResultsFileError(f"{path}: cell {row.get('condition')}/{row.get('architecture')}/seed{row.get('seed')}: "
                               f"field 'success_rate' is {success!r}, not in [0, 1]")
    best = _number(path, row, "best_epoch", optional=True)
    details: dict[str, Any] = {
        "imported_from": {"file": str(path), "generated": generated, "key": row["key"]},
        "curve": {k: [p.get(k) for p in curve] for k in CURVE_FIELDS} if curve else None,
    }
    if cost is not None:
        details["costs"] = {k: _number(path, cost, k) for k in ("fit_s", "selection_rollout_s")}
    return CellResult(
        status="done", success_rate=success, mean_stage=_number(path, row, "mean_stage", optional=True),
        episodes=int(_number(path, row, "episodes") or 0), best_epoch=None if best is None else int(best),
        train_s=_number(path, row, "train_s") or 0.0, eval_s=_number(path, row, "eval_s") or 0.0,
        details=details,
    )


def import_results(grid: Grid, source: str | Path, dry_run: bool = False) -> ImportSummary:
    """Record the finished cells of ``source`` (a study's ``results.json``) whose keys this grid
    plans and has not done; ``dry_run``: only count them. Raises :class:`ResultsFileError`
    naming the file and cell when the file or a row it would import is malformed."""
    path = Path(source)
    doc = _load(path)
    summary = ImportSummary(path)
    by_key: dict[str, list[CellTask]] = {}
    for t in grid.tasks:
        by_key.setdefault(t.key, []).append(t)
    costs = {c.get("key"): c for c in doc.get("costs", []) if isinstance(c, dict)}
    curves: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for p in doc.get("curves", []):
        if isinstance(p, dict):
            curves.setdefault(_spec_of(p), []).append(p)
    seen: set[str] = set()
    todo: list[tuple[CellTask, CellResult, int]] = []
    for row in doc["cells"]:
        if not isinstance(row, dict) or not isinstance(row.get("key"), str):
            raise ResultsFileError(f"{path}: a cell row without a key: {str(row)[:120]}")
        key = row["key"]
        if key in seen:  # equal cells are listed under each of their names; one record serves all
            continue
        seen.add(key)
        if row.get("status") != "done":
            summary.not_done += 1
            continue
        tasks = by_key.get(key)
        if not tasks:
            summary.unmatched += 1
            here = grid.selection.get((row.get("condition"), row.get("selection_seed")))  # type: ignore[arg-type]
            summary.other_data += isinstance(row.get("selection"), str) and here is not None and row["selection"] != here
            continue
        task = tasks[0]
        n = row.get("n_demos")
        if n is not None and n != len(task.view):
            raise ResultsFileError(f"{path}: cell {task.spec.name} (key {key[:12]}): field 'n_demos' is {n!r}, "
                                   f"but the key's selection has {len(task.view)} demos")
        rec = grid.record(task)
        if rec is not None and rec.result.status == "done":
            summary.already_done.append(task.spec.name)
            continue
        result = _result(path, row, costs.get(key), curves.get(_spec_of(row), []), doc.get("generated"))
        todo.append((task, result, int(row.get("attempts") or 1)))
    for task, result, attempts in todo:  # every row read and checked before the first record is written
        outcome = "imported" if dry_run else grid.save_imported(task, result, attempts=attempts)
        {"imported": summary.imported, "busy": summary.running_here,
         "done": summary.already_done}[outcome].append(task.spec.name)
    return summary
