"""Collection wall time: the full ``square-mh`` preset, and the speedup of 2 workers over 1 on a
scaled copy of it, measured in the same run. Prints where the simulated steps went.

    .venv/bin/python benchmarks/bench_collect.py                    # full square-mh + speedup
    .venv/bin/python benchmarks/bench_collect.py --skip-full --per-operator 4
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine  # noqa: E402


def report(label, s) -> None:
    kept_steps = sum(o.kept_steps for o in s.operators)
    print(f"{label}: {s.kept} demos in {s.wall_s:.1f} s; {s.sim_steps} simulated steps "
          f"({kept_steps} in kept demos, {s.sim_steps - kept_steps} in discarded or speculative attempts), "
          f"{s.sim_steps / s.wall_s:.0f} steps/s overall")
    for o in s.operators:
        print(f"    {o.operator:>18}: kept {o.kept}/{o.attempts} attempts, mean length {o.mean_length:.0f}")


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    p.add_argument("--per-operator", type=int, default=8, help="demos per operator for the speedup runs")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--skip-full", action="store_true")
    p.add_argument("--keep", type=Path, help="keep the full square-mh file here (e.g. datasets/square_mh.hdf5)")
    args = p.parse_args()
    from dq_collect import collect, load_recipe

    recipe = load_recipe("square-mh")
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory() as tmp:
        small = recipe.scaled(args.per_operator)
        one = collect(small, Path(tmp) / "w1.hdf5", seed=0, workers=1)
        two = collect(small, Path(tmp) / f"w{args.workers}.hdf5", seed=0, workers=args.workers)
        report(f"scaled ({args.per_operator}/operator), 1 worker", one)
        report(f"scaled ({args.per_operator}/operator), {args.workers} workers", two)
        print(f"speedup {args.workers} workers vs 1: {one.wall_s / two.wall_s:.2f}x (target >= 1.7x)")
        if not args.skip_full:
            out = args.keep or Path(tmp) / "full.hdf5"
            if out.exists():
                out.unlink()
            full = collect(recipe, out, seed=0, workers=args.workers)
            report(f"full square-mh, {args.workers} workers", full)
            print(f"full square-mh wall time: {full.wall_s / 60:.1f} min (target <= 8 min)")


if __name__ == "__main__":
    main()
