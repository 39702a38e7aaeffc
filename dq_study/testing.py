"""A fake :class:`~dq_study.cells.CellRunner` for tests of the grid, caching and analysis.

It trains nothing: its "success rate" is a deterministic function of the cell's demos and
seeds (so identical repeats agree and the cache can be checked), and it writes a JSON-lines
loss log shaped like a trainer's. It can be told to fail, or to report NaN, for named
conditions, and it appends one line per run to ``calls`` so tests can count runs made in
other processes (with ``probe_locks``, each line also says how many cells' locks are held
while it runs).
"""

from __future__ import annotations

import fcntl
import json
import os
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dq_config import read_toml
from dq_study.cells import CellResult, CellTask
from dq_study.config import Problem, StudyConfig
from dq_study.grid import LOCK

__all__ = ["FakeRunner"]


@dataclass(frozen=True)
class FakeRunner:
    fail: tuple[str, ...] = ()  # conditions whose cells raise (a policy error)
    nan: tuple[str, ...] = ()  # conditions whose cells report a NaN success rate
    calls: Path | None = None  # a file that gets one line per run
    probe_locks: bool = False  # each calls line ends with " locks=N": cells whose lock is held now
    epochs: int = 6

    def check(self, config: StudyConfig) -> list[Problem]:
        return []

    def run(self, task: CellTask) -> CellResult:
        spec = task.spec
        if self.calls is not None:
            probe = f" locks={_held_locks(task.workdir.parent)}" if self.probe_locks else ""
            with open(self.calls, "a") as f:
                f.write(f"{spec.name} {os.getpid()}{probe}\n")
        if spec.condition in self.fail:
            raise RuntimeError(f"simulated policy error in {spec.condition}")
        names = ",".join(f"{r.source}:{r.demo}" for r in task.view.refs)
        rng = np.random.default_rng([zlib.crc32(names.encode()), spec.seed, zlib.crc32(spec.architecture.encode())])
        episodes = task.evaluation.episodes
        p = float(np.clip(0.2 + 0.001 * len(task.view) + 0.1 * rng.standard_normal(), 0.0, 1.0))
        success = round(p * episodes) / episodes
        log = task.workdir / "train.jsonl"
        with open(log, "w") as f:
            f.writelines(json.dumps({"epoch": e, "train_loss": 2.0 / (e + 1), "valid_loss": 1.0 + 0.1 * (e - 2) ** 2}) + "\n" for e in range(self.epochs))
        return CellResult(
            status="done", success_rate=float("nan") if spec.condition in self.nan else success,
            mean_stage=2.0 + success, episodes=episodes, best_epoch=self.epochs - 1, log=log.name,
            details={"fake": True},
        )


def load_toml_dict(path: Path) -> dict:
    """A stand-in training-config loader (``PolicyRunner(config_loader=...)``): the TOML as a dict
    (:func:`dq_config.read_toml`: an unreadable file raises :class:`~dq_config.ConfigUnreadable`)."""
    return read_toml(path)[1]


def _held_locks(cells: Path) -> int:
    """How many cells' ``running.lock`` files someone holds (a lock taken and dropped at once)."""
    held = 0
    for lock in cells.glob(f"*/{LOCK}"):
        fd = os.open(lock, os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fd, fcntl.LOCK_UN)
        except BlockingIOError:
            held += 1
        finally:
            os.close(fd)
    return held
