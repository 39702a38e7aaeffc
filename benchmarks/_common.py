"""Shared helpers of the benchmark scripts: machine description, interleaved timing, and typed
access to raw HDF5 nodes (baselines and defect injection work below the dataset layer)."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    import h5py


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"


class ResultsLog:
    """Lines a benchmark prints and, with ``out``, writes to a results file, headed by the command,
    the revision, the machine and the load average."""

    def __init__(self, script: str, extra: str = "") -> None:
        self.lines: list[str] = []
        root = Path(__file__).resolve().parents[1]
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()
        self.say(f"command: benchmarks/{script} {' '.join(sys.argv[1:])}")
        self.say(f"revision: {rev}; machine: {machine()}{'; ' + extra if extra else ''}")
        self.say(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    def say(self, line: str) -> None:
        print(line, flush=True)
        self.lines.append(line)

    def write(self, out: Path | None) -> None:
        if out is not None:
            out.write_text("\n".join(self.lines) + "\n")


def interleaved(runs: dict[str, Callable[[], int]], rounds: int) -> dict[str, float]:
    """Alternate the candidates ``rounds`` times (machines here are noisy); return units/s each.

    Each callable does one batch of work and returns how many units (steps, frames) it did.
    """
    return {name: float(sum(n for n, _ in r) / sum(dt for _, dt in r))
            for name, r in interleaved_rounds(runs, rounds).items()}


def interleaved_rounds(runs: dict[str, Callable[[], int]], rounds: int) -> dict[str, list[tuple[int, float]]]:
    """Like :func:`interleaved`, but every round's ``(units, seconds)`` per candidate, so a
    benchmark can also report the median of per-round ratios (robust to bursts of noise from
    other tenants, which hit one round rather than the whole run)."""
    out: dict[str, list[tuple[int, float]]] = {name: [] for name in runs}
    for _ in range(rounds):
        for name, fn in runs.items():
            t0 = time.perf_counter()
            c0 = time.process_time()
            n = fn()
            out[name].append((n, time.perf_counter() - t0))
            CPU_SECONDS[name] = CPU_SECONDS.get(name, 0.0) + time.process_time() - c0
    return out


# Process CPU seconds per candidate, filled by interleaved_rounds: less sensitive than wall time
# to CPU taken by other tenants of the host (steal), so benchmarks print both.
CPU_SECONDS: dict[str, float] = {}


def h5_group(parent: h5py.Group, key: str) -> h5py.Group:
    """``parent[key]``, which must be a group (h5py types it as Group | Dataset | Datatype)."""
    import h5py

    node = parent[key]
    if not isinstance(node, h5py.Group):
        raise TypeError(f"{parent.name}/{key}: not an HDF5 group")
    return node


def h5_dataset(parent: h5py.Group, key: str) -> h5py.Dataset:
    """``parent[key]``, which must be a dataset."""
    import h5py

    node = parent[key]
    if not isinstance(node, h5py.Dataset):
        raise TypeError(f"{parent.name}/{key}: not an HDF5 dataset")
    return node
