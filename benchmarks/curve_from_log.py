"""The learning curve a ``dq train --eval-every N`` run logged: per evaluation point, training
steps and time, losses, success and mean rubric stage of the selection episodes; then the chosen
checkpoint and its fresh final episodes (``selection.json``).

    .venv/bin/python benchmarks/curve_from_log.py RUN [RUN ...]

Nothing is rerun: the figures are the run's own log. Several runs (training seeds) print one
block each, then the final figures side by side with their mean and standard deviation.
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import json
from pathlib import Path

import numpy as np

from dq_rollouts import wilson_interval



def curve(run: Path) -> dict:
    epochs, evals, configs = {}, [], []
    for line in (run / "log.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r.get("event") == "epoch":
            epochs[r["epoch"]] = r
        elif "episodes" in r and "checkpoint" in r:
            evals.append(r)
        elif "config" in r:
            configs.append(r)
    rows = []
    for r in evals:
        epoch = int(r["checkpoint"].split("_")[1].split(".")[0])
        e = epochs.get(epoch, {})
        eps = r["episodes"]
        rows.append({"epoch": epoch, "steps": e.get("global_step"), "train_s": e.get("wall_s"),
                     "train_loss": e.get("train_loss"), "valid_loss": e.get("valid_loss"),
                     "success": sum(bool(x["success"]) for x in eps), "n": len(eps),
                     "mean_stage": float(np.mean([x["max_stage"] for x in eps])),
                     "stages": [x["max_stage"] for x in eps]})
    rows = sorted({r["epoch"]: r for r in rows}.values(), key=lambda r: r["epoch"])  # a resumed run may repeat one
    sel = json.loads((run / "selection.json").read_text()) if (run / "selection.json").exists() else None
    last = epochs[max(epochs)] if epochs else {}
    return {"run": run.name, "rows": rows, "selection": sel, "steps": last.get("global_step"),
            "train_s": last.get("wall_s"), "seed": configs[0].get("seed") if configs else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path)
    a = ap.parse_args()
    finals = []
    for run in a.runs:
        c = curve(run)
        print(f"## {c['run']}: {c['steps']} steps, {c['train_s'] or 0:.0f} s of training (evaluations excluded)")
        print(f"{'steps':>7} {'train_s':>8} {'train_loss':>11} {'valid_loss':>11} {'success':>8} {'mean_stage':>11}  stages")
        for r in c["rows"]:
            vl = f"{r['valid_loss']:.4f}" if r["valid_loss"] is not None else "-"
            print(f"{r['steps'] or 0:7d} {r['train_s'] or 0:8.0f} {r['train_loss'] or float('nan'):11.4f} {vl:>11} "
                  f"{r['success']:>4}/{r['n']:<3} {r['mean_stage']:11.1f}  {r['stages']}")
        s = c["selection"]
        if s:
            f, sel = s["final"], s["selection"]
            k = round(f["success_rate"] * f["episodes"])
            lo, hi = wilson_interval(k, f["episodes"])
            finals.append(f["success_rate"])
            print(f"final: chosen epoch {s['chosen_epoch']}, selection {sel['success_rate']:.0%} of {sel['episodes']} "
                  f"(seed {sel['seed']}); fresh {k}/{f['episodes']} = {f['success_rate']:.0%} (Wilson {lo:.0%}-{hi:.0%}, "
                  f"seed {f['seed']}), mean stage {f['mean_stage']:.2f}")
        print()
    if len(finals) > 1:
        print(f"final success over {len(finals)} runs: {' / '.join(f'{x:.0%}' for x in finals)}; "
              f"mean {np.mean(finals):.3f} +- {np.std(finals):.3f} (std)")


if __name__ == "__main__":
    main()
