"""Long fuzz run: corrupted HDF5 files and LeRobot folders against DQ's dataset layer.

    python benchmarks/bench_fuzz.py --cases 10000 [--seed 0] [--timeout 30] [--workers 2] [--metadata]

``--metadata``: only the cases aimed at the file's metadata (byte flips and zeroed runs in the
superblock, object headers, heaps and B-trees) under table(), dq info, dq metrics and dq quality run.

Prints the counts the project holds at zero (untyped exceptions, hangs, crashes, modified
sources), the untyped classes (type and innermost frame) and the machine. The cases are those of
``tests/fuzz/harness.py`` (the test suite runs a few hundred of them).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import dq_numerics.auto  # noqa: E402, F401  (first: pins the kernels numpy loads with)
from tests.fuzz import harness  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per case before it counts as a hang")
    ap.add_argument("--workers", type=int, default=1, help="worker processes")
    ap.add_argument("--metadata", action="store_true", help="only the metadata-aimed cases")
    args = ap.parse_args()

    def progress(i: int) -> None:
        if (i + 1) % 500 == 0:
            print(f"  {i + 1} cases", flush=True)

    s = harness.run(args.cases, seed=args.seed, timeout_s=args.timeout, progress=progress, workers=args.workers,
                   focus=args.metadata)
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    print(f"machine: {platform.machine()} {os.cpu_count()} cores, load {load}, python {platform.python_version()}")
    print(s.line())
    print(f"per case: {1000 * s.seconds / max(s.cases, 1):.0f} ms")
    for cls, n in s.untyped.most_common():
        print(f"  untyped {n:5d}  {cls}")
    for label in s.untyped_cases[:20]:
        print(f"  untyped   {label}")
    for label in s.hangs[:20]:
        print(f"  hang      {label}")
    for label in s.crashes[:20]:
        print(f"  crash     {label}")
    for label in s.modified[:20]:
        print(f"  modified  {label}")
    return 0 if not (s.counts["untyped"] or s.hangs or s.crashes or s.modified) else 1


if __name__ == "__main__":
    raise SystemExit(main())
