"""A training folder copied for another evaluation protocol, without retraining.

A run is a pure function of (view, config, seed) and its evaluations never touch the training's
randomness (:mod:`dq_policies.trainer`), so the snapshots of a run made elsewhere (``dq train``,
another machine, another study) are the snapshots any run of the same view, config and seed
would make. :func:`copy_run_for_evaluation` copies what a resumed :func:`~dq_policies.trainer.train`
needs to pick its own best checkpoint: the resumable state, the last checkpoint, the snapshot of
every evaluation epoch and the log without its evaluations. Resumed with an evaluator, the
trainer then evaluates each snapshot (its catch-up) and continues training if the source stopped
early. The source folder is only read.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from dq_datasets.atomic import atomic_path
from dq_policies.checkpoint import CheckpointError
from dq_policies.snapshots import STATE, evaluation_epochs, snapshot_name
from dq_policies.train_state import read_train_state_info

__all__ = ["COPY_RECORD", "copy_run_for_evaluation"]

COPY_RECORD = "copied_from.json"


def copy_run_for_evaluation(src: str | Path, dst: str | Path) -> dict[str, object]:
    """Copy run folder ``src`` to the new folder ``dst`` (atomically); returns what was copied
    (also written to ``dst/copied_from.json``). Raises
    :class:`~dq_policies.checkpoint.CheckpointError` naming the file when ``src`` has no training
    state or lacks the snapshot of one of its evaluation epochs."""
    src, dst = Path(src), Path(dst)
    info = read_train_state_info(src / STATE)
    epoch = int(info["epoch"])
    epochs = evaluation_epochs(info)
    snaps = [snapshot_name(e) for e in epochs]
    missing = [e for e, name in zip(epochs, snaps) if not (src / name).is_file()]
    if missing:
        raise CheckpointError(src / snapshot_name(missing[0]), "file",
                              f"{src}: no snapshot of evaluation epoch {missing[0]} ({len(missing)} of "
                              f"{len(snaps)} missing); the run's evaluations cannot be redone")
    log = src / "log.jsonl"
    kept = [line for line in (log.read_text().splitlines() if log.is_file() else [])
            if line.strip() and json.loads(line).get("event") != "eval"]
    record = {"source": str(src.resolve()), "epoch": epoch, "global_step": int(info["global_step"]),
              "seed": info.get("seed"), "snapshots": snaps}
    with atomic_path(dst, is_dir=True) as tmp:
        for name in (STATE, "last.safetensors", *snaps):
            if (src / name).is_file():
                shutil.copyfile(src / name, tmp / name)
        (tmp / "log.jsonl").write_text("".join(line + "\n" for line in kept))
        (tmp / COPY_RECORD).write_text(json.dumps(record, indent=2))
    return record
