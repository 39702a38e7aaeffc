"""Which ``epoch_NNNN.safetensors`` snapshots of a training folder matter, and pruning the rest.

The trainer (:mod:`dq_policies.trainer`) keeps a snapshot every ``train.checkpoint_every``
epochs, at each evaluation and at the last epoch; resuming needs only ``last.state.safetensors``.
What a finished run's later uses read are the evaluation epochs' snapshots: choosing the best
checkpoint again (the trainer's catch-up), another selection protocol (adoption,
:mod:`dq_policies.run_copy`) and learning curves at evaluation epochs. :func:`prune_snapshots`
deletes the others (``best``, ``last`` and the state always stay), which is most of a
Diffusion run's disk: one file per ``checkpoint_every`` epochs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dq_policies.train_state import read_train_state_info

__all__ = ["STATE", "PruneResult", "evaluation_epochs", "prune_snapshots", "snapshot_name"]

STATE = "last.state.safetensors"
_SNAPSHOT = re.compile(r"epoch_(\d{4,})\.safetensors")


def snapshot_name(epoch: int) -> str:
    return f"epoch_{epoch:04d}.safetensors"


def evaluation_epochs(info: dict[str, Any]) -> list[int]:
    """The evaluation epochs up to the state's epoch (``info``: a training state's info)."""
    every = int(info["config"]["train"].get("eval_every", 0))
    return list(range(every, int(info["epoch"]) + 1, every)) if every > 0 else []


@dataclass(frozen=True)
class PruneResult:
    removed: tuple[str, ...]  # file names, in epoch order
    freed_bytes: int
    kept: int  # snapshots left


def prune_snapshots(run_dir: str | Path) -> PruneResult:
    """Delete the snapshots of ``run_dir`` that are neither an evaluation epoch's nor the last
    planned epoch's. Each deletion is one file, so an interrupted prune leaves a usable folder.
    Raises :class:`~dq_policies.checkpoint.CheckpointError` when the folder has no training state
    (nothing says which epochs were evaluated)."""
    run_dir = Path(run_dir)
    info = read_train_state_info(run_dir / STATE)
    keep = {snapshot_name(e) for e in evaluation_epochs(info)}
    keep.add(snapshot_name(int(info["config"]["train"]["epochs"])))
    snaps = sorted((int(m.group(1)), p) for p in run_dir.iterdir()
                   if (m := _SNAPSHOT.fullmatch(p.name)) and p.is_file())
    removed, freed = [], 0
    for _, path in snaps:
        if path.name in keep:
            continue
        size = path.stat().st_size
        path.unlink()
        removed.append(path.name)
        freed += size
    return PruneResult(tuple(removed), freed, len(snaps) - len(removed))
