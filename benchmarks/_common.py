"""Shared helpers of the benchmark scripts: machine description and interleaved timing."""

from __future__ import annotations

import os
import platform
import time
from typing import Callable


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


def interleaved(runs: dict[str, Callable[[], int]], rounds: int) -> dict[str, float]:
    """Alternate the candidates ``rounds`` times (machines here are noisy); return units/s each.

    Each callable does one batch of work and returns how many units (steps, frames) it did.
    """
    totals = {name: [0, 0.0] for name in runs}
    for _ in range(rounds):
        for name, fn in runs.items():
            t0 = time.perf_counter()
            n = fn()
            totals[name][0] += n
            totals[name][1] += time.perf_counter() - t0
    return {name: n / dt for name, (n, dt) in totals.items()}
