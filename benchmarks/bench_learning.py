"""Learning curves of background training runs: success and mean rubric stage against training
time, for the snapshots (``epoch_NNNN.safetensors``) of one or more run folders.

    .venv/bin/python benchmarks/bench_learning.py runs/bc_rnn_cpu_ph_seed0 --epochs 50 100 150 --episodes 10

Evaluation is the project's one rollout engine (``dq_rollouts.evaluate``, what ``dq evaluate``
runs): ``--workers N`` local processes, episodes a pure function of ``--seed``.

The default evaluation seed (100000) is apart from the collection and training-time evaluation
seeds: never tune on it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine

EVAL_SEED = 100_000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--epochs", type=int, nargs="*", help="snapshots to evaluate [all]")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=EVAL_SEED, help="evaluation seed (dq evaluate --seed)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--envs-per-worker", type=int, default=1, help="episodes a worker steps in lock step")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    a = ap.parse_args()
    from dq_rollouts import EvalOptions, evaluate, wilson_interval

    opts = EvalOptions(episodes=a.episodes, seed=a.seed, workers=a.workers, envs_per_worker=a.envs_per_worker)
    print(f"machine: {machine()}; load {os.getloadavg()[0]:.1f}; dq_rollouts.evaluate, {a.workers} workers x "
          f"{a.envs_per_worker} envs, {a.episodes} episodes per point, seed {a.seed}")
    rows = []
    for run in a.runs:
        log = {r["epoch"]: r for r in map(json.loads, (run / "log.jsonl").read_text().splitlines())
               if r.get("event") == "epoch"}
        snaps = sorted(run.glob("epoch_*.safetensors"))
        for snap in snaps:
            epoch = int(snap.stem.split("_")[1])
            if a.epochs and epoch not in a.epochs:
                continue
            t0 = time.perf_counter()
            result = evaluate(str(snap), opts)
            successes = round(result.success_rate * result.n)
            res = {"success_rate": result.success_rate, "mean_stage": result.mean_stage, "episodes": result.n,
                   "success_ci95": list(wilson_interval(successes, result.n)),
                   "stages": [e["max_stage"] for e in result.episodes], "eval_s": time.perf_counter() - t0}
            rec = log.get(epoch, {})
            row = {"run": run.name, "epoch": epoch, "steps": rec.get("global_step"), "train_wall_s": rec.get("wall_s"),
                   "train_loss": rec.get("train_loss"), "valid_loss": rec.get("valid_loss"),
                   **{k: res[k] for k in ("success_rate", "success_ci95", "mean_stage", "episodes", "stages", "eval_s")
                      if k in res}}
            rows.append(row)
            print(f"{run.name:28s} epoch {epoch:4d} steps {row['steps']} train {row['train_wall_s'] or 0:7.0f} s  "
                  f"success {row['success_rate']:.2f} (Wilson {row['success_ci95'][0]:.2f}-{row['success_ci95'][1]:.2f})  mean stage {row['mean_stage']:.2f}  stages {row.get('stages')}  "
                  f"(eval {row.get('eval_s', 0):.0f} s, load {os.getloadavg()[0]:.1f})", flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
