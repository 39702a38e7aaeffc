"""BC-RNN learning per step: DQ's trainer against robomimic 0.3.0's own, same file, same recipe,
same evaluation.

    .venv/bin/python benchmarks/bench_bc_rnn_robomimic.py --file square_ph.hdf5 --runs RUNS \\
        --robomimic-python V/bin/python --seeds 0 1 2 --epochs 50 100 --episodes 50

For each training seed: (1) ``dq train bc_rnn_cpu FILE --seed S --threads 1 --no-eval`` (DQ's
recipe: a seeded 10 % validation split of the demos); (2) the same with ``[train] validate =
false`` (every demo trains, as robomimic does with no filter key); (3) robomimic's ``algo_factory``
+ ``TrainUtils.run_epoch`` on its ``SequenceDataset`` with the same hyper-parameters
(``_robomimic_bc_rnn.py`` in robomimic's environment: ``python3.11 -m venv V && V/bin/pip install
torch==2.14.1 torchvision==0.29.1 robomimic==0.3.0 six``). robomimic's weights at each epoch are
converted into a DQ checkpoint (same architecture: the LSTM's input columns permuted from
robomimic's sorted observation order to the config's, its observation statistics as the model's
normalisation buffers); the conversion is checked by the negative log-likelihood both networks give
one raw window (must agree to 1e-4). Then every checkpoint is evaluated by the project's rollout
engine (``dq_rollouts.evaluate``, what ``dq evaluate`` runs) on the same episodes (``--eval-seed``,
apart from every seed used for training or tuning).

Resumable: a run, snapshot or evaluation already in ``--runs`` is reused. Prints a table (success,
Wilson 95 % interval, mean rubric stage) and writes ``--json``.
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _common import machine

from dq_rollouts import wilson_interval

HERE = Path(__file__).resolve().parent
EVAL_SEED = 100_000
OBS = ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]



def variant_config(runs: Path) -> Path:
    """``bc_rnn_cpu`` with ``[train] validate = false``."""
    from importlib.resources import files

    text = files("dq_policies").joinpath("configs/bc_rnn_cpu.toml").read_text()
    path = runs / "bc_rnn_cpu_all_demos.toml"
    path.write_text(text.replace("[train]\n", "[train]\nvalidate = false\n", 1))
    return path


def train_dq(config: str, data: Path, out: Path, seed: int, epochs: int) -> float:
    if (out / f"epoch_{epochs:04d}.safetensors").exists():
        return float("nan")
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dq_cli.main", "train", config, str(data), "--out", str(out), "--seed",
                    str(seed), "--threads", "1", "--epochs", str(epochs), "--no-eval"], check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def train_robomimic(py: str, data: Path, out: Path, seed: int, epochs: list[int]) -> None:
    if all((out / f"epoch_{e:04d}.npz").exists() for e in epochs):
        return
    subprocess.run([py, str(HERE / "_robomimic_bc_rnn.py"), str(data), "--out", str(out), "--seed", str(seed),
                    "--epochs", *map(str, epochs)], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def convert(npz: Path, template: Path, out: Path) -> float:
    """robomimic's weights into a DQ checkpoint shaped like ``template``; returns |NLL difference|."""
    import torch

    from dq_policies.base import BatchWindows
    from dq_policies.checkpoint import read_checkpoint, save_checkpoint

    z = np.load(npz, allow_pickle=False)
    info = json.loads(str(z["info"]))
    model, meta = read_checkpoint(template)
    keys = list(meta["obs_dims"])
    dims = meta["obs_dims"]
    # robomimic concatenates observations in info["obs_order"]; DQ in the config's order
    offsets, o = {}, 0
    for k in info["obs_order"]:
        offsets[k] = np.arange(o, o + dims[k])
        o += dims[k]
    perm = np.concatenate([offsets[k] for k in keys])
    w = {k[2:]: z[k] for k in z.files if k.startswith("w/")}
    state = model.state_dict()
    new = {}
    for name in state:
        if name.startswith("rnn."):
            arr = w[f"nets.rnn.nets.{name[4:]}"]
            if name == "rnn.weight_ih_l0":
                arr = arr[:, perm]
            new[name] = torch.from_numpy(np.ascontiguousarray(arr))
        elif name.split(".")[0] in ("mean_head", "scale_head", "logit_head"):
            head = {"mean_head": "mean", "scale_head": "scale", "logit_head": "logits"}[name.split(".")[0]]
            new[name] = torch.from_numpy(w[f"nets.decoder.nets.{head}.{name.split('.')[1]}"])
        elif name == "obs_mean":
            new[name] = torch.from_numpy(np.concatenate([z[f"stats/{k}/mean"] for k in keys]))
        elif name == "obs_std":
            new[name] = torch.from_numpy(np.concatenate([z[f"stats/{k}/std"] for k in keys]))
        else:
            new[name] = state[name]  # unused by BC-RNN's forward (min/max buffers), kept from the template
    unused = {k for k in w if not k.startswith("nets.rnn.per_step_net")} - {
        f"nets.rnn.nets.{n[4:]}" for n in state if n.startswith("rnn.")} - {
        f"nets.decoder.nets.{h}.{p}" for h in ("mean", "scale", "logits") for p in ("weight", "bias")}
    if unused:
        raise SystemExit(f"{npz}: robomimic weights not converted: {sorted(unused)}")
    model.load_state_dict({k: v.to(state[k].dtype) for k, v in new.items()})
    model.train()
    obs = torch.from_numpy(np.concatenate([z[f"probe/obs/{k}"] for k in keys], axis=1))[None].float()
    act = torch.from_numpy(z["probe/actions"])[None].float()
    with torch.no_grad():
        nll = float(model.loss(BatchWindows(obs, act, torch.ones(act.shape[:2], dtype=torch.bool))))
    diff = abs(nll - float(z["probe/nll"]))
    meta = {**meta, "epoch": info["epoch"], "global_step": info["global_step"], "seed": info["seed"],
            "losses": {"train": info["train_loss"]}, "trained_by": f"robomimic {info['robomimic']} (converted)"}
    save_checkpoint(out, model.eval(), meta)
    return diff


def evaluate(ckpt: Path, episodes: int, seed: int, workers: int) -> dict:
    cache = ckpt.with_suffix(f".eval_{seed}_{episodes}.json")
    if cache.exists():
        return json.loads(cache.read_text())
    from dq_rollouts import EvalOptions, evaluate as run

    t = time.perf_counter()
    r = run(str(ckpt), EvalOptions(episodes=episodes, seed=seed, workers=workers))
    res = {"success": sum(bool(e["success"]) for e in r.episodes), "n": r.n, "mean_stage": r.mean_stage,
           "eval_s": time.perf_counter() - t, "env_steps": r.env_steps}
    cache.write_text(json.dumps(res))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--file", type=Path, required=True)
    ap.add_argument("--runs", type=Path, required=True, help="folder for the runs (resumable)")
    ap.add_argument("--robomimic-python", default=os.environ.get("ROBOMIMIC_PYTHON"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--epochs", type=int, nargs="+", default=[50, 100], help="snapshots (100 steps each)")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--eval-seed", type=int, default=EVAL_SEED)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--arms", nargs="+", default=["dq", "dq_all_demos", "robomimic"])
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    if "robomimic" in a.arms and not a.robomimic_python:
        ap.error("--robomimic-python (or ROBOMIMIC_PYTHON) must name robomimic's environment's python")
    a.runs.mkdir(parents=True, exist_ok=True)
    last = max(a.epochs)
    cfg_all = variant_config(a.runs)
    print(f"machine: {machine()}; load {os.getloadavg()[0]:.1f}; file {a.file.name}; eval seed {a.eval_seed}, "
          f"{a.episodes} episodes, {a.workers} worker(s)", flush=True)
    rows = []
    for seed in a.seeds:
        dq_run, all_run, rm_run = (a.runs / f"{arm}_s{seed}" for arm in ("dq", "dq_all_demos", "robomimic"))
        walls = {}
        if "dq" in a.arms or "robomimic" in a.arms:  # robomimic's conversion takes DQ's checkpoint as its template
            walls["dq"] = train_dq("bc_rnn_cpu", a.file, dq_run, seed, last)
        if "dq_all_demos" in a.arms:
            walls["dq_all_demos"] = train_dq(str(cfg_all), a.file, all_run, seed, last)
        if "robomimic" in a.arms:
            t = time.perf_counter()
            train_robomimic(a.robomimic_python, a.file, rm_run, seed, a.epochs)
            walls["robomimic"] = time.perf_counter() - t
            for e in a.epochs:
                diff = convert(rm_run / f"epoch_{e:04d}.npz", dq_run / f"epoch_{e:04d}.safetensors",
                               rm_run / f"epoch_{e:04d}.safetensors")
                if diff > 1e-4:
                    raise SystemExit(f"{rm_run}/epoch_{e:04d}: converted network's NLL differs by {diff:.2e}")
        for arm in a.arms:
            run = {"dq": dq_run, "dq_all_demos": all_run, "robomimic": rm_run}[arm]
            for e in a.epochs:
                res = evaluate(run / f"epoch_{e:04d}.safetensors", a.episodes, a.eval_seed, a.workers)
                lo, hi = wilson_interval(res["success"], res["n"])
                row = {"arm": arm, "seed": seed, "steps": e * 100, **res, "wilson": [lo, hi],
                       "train_wall_s": walls.get(arm)}
                rows.append(row)
                print(f"{arm:13s} seed {seed} {e * 100:6d} steps: {res['success']:2d}/{res['n']} "
                      f"({lo:.0%}-{hi:.0%})  mean stage {res['mean_stage']:.2f}  eval {res['eval_s']:.0f} s "
                      f"({res['env_steps'] / res['eval_s']:.0f} env steps/s)  load {os.getloadavg()[0]:.1f}",
                      flush=True)
    print("\nmean success over seeds (std):")
    for arm in a.arms:
        for e in a.epochs:
            s = [r["success"] / r["n"] for r in rows if r["arm"] == arm and r["steps"] == e * 100]
            print(f"  {arm:13s} {e * 100:6d} steps: {np.mean(s):.3f} +- {np.std(s):.3f}  ({len(s)} seeds)")
    if a.json:
        a.json.write_text(json.dumps({"machine": machine(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
