"""Learning curves of background training runs: success and mean rubric stage against training
time, for the snapshots (``epoch_NNNN.safetensors``) of one or more run folders.

    .venv/bin/python benchmarks/bench_learning.py /work/runs/bc_rnn_cpu_ph_seed0 --epochs 50 100 150 --episodes 10

STOPGAP evaluator: ``dq_rollouts`` (the project's rollout engine and ``dq evaluate``) is built in
parallel and not in this tree yet, so ``stopgap_evaluator`` below is a plain in-process loop over
``gym.make("DQ/Square-v0")`` used by this script only. ``--evaluator MODULE:FACTORY`` takes the
real one instead: ``FACTORY(episodes=N, seed=S)`` must return ``evaluator(policy, epoch) -> dict``
with ``success_rate`` and ``mean_stage`` (the contract of ``dq_policies.train.train``).

Evaluation seeds start at 100000, far from the collection seeds: they are never used for tuning.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine

EVAL_SEED = 100_000


def stopgap_evaluator(episodes: int = 10, seed: int = EVAL_SEED, horizon: int = 400) -> Callable[[Any, int], dict]:
    """STOPGAP (see the module docstring): sequential episodes in one env."""
    import gymnasium as gym

    import dq_envs  # noqa: F401  (registers DQ/Square-v0)

    env = gym.make("DQ/Square-v0", max_episode_steps=horizon)

    def evaluate(policy: Any, epoch: int) -> dict:
        stages, successes, lengths = [], [], []
        t0 = time.perf_counter()
        for ep in range(episodes):
            obs, info = env.reset(seed=seed + ep)
            policy.reset(seed=seed + ep)
            best, ok, n = int(info["task_stage"]), False, 0
            for n in range(1, horizon + 1):
                obs, _, terminated, truncated, info = env.step(policy.act(obs))
                best = max(best, int(info["task_stage"]))
                ok = ok or bool(info["is_success"])
                if ok or terminated or truncated:
                    break
            stages.append(best)
            successes.append(ok)
            lengths.append(n)
        return {"success_rate": float(np.mean(successes)), "mean_stage": float(np.mean(stages)),
                "episodes": episodes, "stages": stages, "mean_length": float(np.mean(lengths)),
                "eval_s": time.perf_counter() - t0}

    return evaluate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--epochs", type=int, nargs="*", help="snapshots to evaluate [all]")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--evaluator", help="MODULE:FACTORY of the real evaluator (dq_rollouts)")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from dq_policies.checkpoint import load_checkpoint_policy

    if a.evaluator:
        mod, fn = a.evaluator.split(":")
        evaluator = getattr(importlib.import_module(mod), fn)(episodes=a.episodes, seed=EVAL_SEED)
    else:
        evaluator = stopgap_evaluator(a.episodes)
    print(f"machine: {machine()}; load {os.getloadavg()[0]:.1f}; evaluator: {a.evaluator or 'STOPGAP gym loop'}")
    rows = []
    for run in a.runs:
        log = {r["epoch"]: r for r in map(json.loads, (run / "log.jsonl").read_text().splitlines())
               if r.get("event") == "epoch"}
        snaps = sorted(run.glob("epoch_*.safetensors"))
        for snap in snaps:
            epoch = int(snap.stem.split("_")[1])
            if a.epochs and epoch not in a.epochs:
                continue
            res = evaluator(load_checkpoint_policy(snap), epoch)
            rec = log.get(epoch, {})
            row = {"run": run.name, "epoch": epoch, "steps": rec.get("global_step"), "train_wall_s": rec.get("wall_s"),
                   "train_loss": rec.get("train_loss"), "valid_loss": rec.get("valid_loss"),
                   **{k: res[k] for k in ("success_rate", "mean_stage", "episodes", "stages", "eval_s") if k in res}}
            rows.append(row)
            print(f"{run.name:28s} epoch {epoch:4d} steps {row['steps']} train {row['train_wall_s'] or 0:7.0f} s  "
                  f"success {row['success_rate']:.2f}  mean stage {row['mean_stage']:.2f}  stages {row.get('stages')}  "
                  f"(eval {row.get('eval_s', 0):.0f} s, load {os.getloadavg()[0]:.1f})", flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
