"""Gradient steps/s of our models at a few sizes on this machine: the measurements behind the
``*_cpu`` configs' sizes (see the comments in ``dq_policies/configs/*_cpu.toml``).

    .venv/bin/python benchmarks/bench_train_sizes.py [--threads 1]

Random batches of the real shapes (23-d observations, 7-d actions; BC-RNN windows of 10 steps,
Diffusion windows of 16), the models' own loss and optimiser; no baseline (bench_train.py
compares BC-RNN with robomimic's trainer).
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import os
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine

from dq_policies.algos import build_model, make_optimizer
from dq_policies.base import BatchWindows, NormStats
from dq_policies.config import config_from_dict


def steps_per_s(algo: str, model: dict, batch: int, steps: int) -> tuple[float, float]:
    cfg = config_from_dict({"algo": algo, "model": model, "train": {"batch_size": batch}})
    m = build_model(cfg, 23, 7, NormStats.neutral(23, 7))
    opt = make_optimizer(cfg, m)
    length = 10 if algo == "bc_rnn" else 16
    b = BatchWindows(torch.randn(batch, length, 23), torch.rand(batch, length, 7) * 2 - 1,
                     torch.ones(batch, length, dtype=torch.bool))
    g = torch.Generator().manual_seed(0)
    t = time.perf_counter()
    for i in range(steps + 3):
        if i == 3:  # after 3 warm-up steps
            t = time.perf_counter()
        loss = m.loss(b, g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return steps / (time.perf_counter() - t), sum(p.numel() for p in m.parameters()) / 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=15)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    print(f"machine: {machine()}; torch {torch.__version__}, {a.threads} thread(s); load {os.getloadavg()[0]:.1f}")
    for h in (100, 200, 400):
        r, n = steps_per_s("bc_rnn", {"rnn_hidden": h}, 100, a.steps)
        print(f"bc_rnn LSTM 2 x {h} batch 100: {r:6.2f} steps/s ({n:.2f} M params)", flush=True)
    for dd in ([32, 64, 128], [64, 128, 256]):
        for batch in (64, 256):
            r, n = steps_per_s("diffusion", {"down_dims": dd}, batch, max(3, a.steps // 3))
            print(f"diffusion down dims {dd} batch {batch}: {r:6.2f} steps/s ({n:.2f} M params)", flush=True)
    print(f"load after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
