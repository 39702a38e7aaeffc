"""The robomimic 0.3.0 side of bench_bc_rnn_robomimic.py, run in its own environment (never imports DQ).

Trains robomimic's own BC-RNN-GMM (``algo_factory`` + ``TrainUtils.run_epoch`` over a DataLoader
on its ``SequenceDataset``, as robomimic's ``train.py`` builds them) with ``bc_rnn_cpu``'s
hyper-parameters on one file, and writes the policy network's weights at the requested epochs as
``.npz`` files (numpy arrays, no pickle) with robomimic's observation normalisation statistics,
the observation order robomimic's encoder concatenates, and a probe: the negative log-likelihood
robomimic's network gives one fixed window of raw data, so the other side can check that the
converted weights compute the same function.

robomimic's rollout loop is not used (its robosuite env module imports ``mujoco_py``); both
trainers' policies are evaluated by the same engine on the same seeds on the other side.
"""

# robomimic lives in that other environment, not in the project's: its imports cannot resolve here.
# pyright: reportMissingImports=false

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from typing import Any

import h5py
import numpy as np
import torch

OBS = ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]


def make_config(data: str, args: argparse.Namespace):
    from robomimic.config import config_factory

    c = config_factory("bc")
    with c.unlocked():
        c.train.data = data
        c.train.output_dir = tempfile.mkdtemp(prefix="robomimic_bc_rnn_")
        c.train.seed = args.seed
        c.train.batch_size = args.batch
        c.train.seq_length = args.seq
        c.train.frame_stack = 1
        c.train.hdf5_cache_mode = "all"
        c.train.hdf5_filter_key = args.filter_key
        c.train.hdf5_normalize_obs = True
        c.train.num_data_workers = 0
        c.train.cuda = False
        c.algo.optim_params.policy.learning_rate.initial = args.lr
        c.algo.actor_layer_dims = ()
        c.algo.gmm.enabled = True
        c.algo.gmm.num_modes = 5
        c.algo.gmm.min_std = 1e-4
        c.algo.gmm.low_noise_eval = True
        c.algo.rnn.enabled = True
        c.algo.rnn.horizon = args.seq
        c.algo.rnn.hidden_dim = args.hidden
        c.algo.rnn.num_layers = 2
        c.observation.modalities.obs.low_dim = list(OBS)
        c.observation.modalities.obs.rgb = []
    return c


def normalize_obs(obs_dict: dict, obs_normalization_stats: dict) -> dict:
    """robomimic's normalisation, broadcast over the window: 0.3.0's own ``normalize_obs`` asserts
    that a ``(seq, D)`` window has the ``(1, D)`` shape of its statistics, so
    ``hdf5_normalize_obs`` fails for any ``seq_length > 1`` there; the arithmetic is the same."""
    out = dict(obs_dict)
    for k in obs_dict:
        mean = np.asarray(obs_normalization_stats[k]["mean"]).reshape(-1)
        std = np.asarray(obs_normalization_stats[k]["std"]).reshape(-1)
        out[k] = (obs_dict[k] - mean) / std
    return out


def probe(model, data: str, stats: dict, seq: int) -> dict[str, np.ndarray]:
    """One raw window (demo_0, steps 0..seq-1) and robomimic's NLL of its actions, in training mode."""
    with h5py.File(data, "r") as f:
        group: Any = f["data"]
        demo = sorted(group.keys(), key=lambda s: int(s.split("_")[1]))[0]
        raw = {k: np.asarray(group[f"{demo}/obs/{k}"][:seq], dtype=np.float32) for k in OBS}
        actions = np.asarray(group[f"{demo}/actions"][:seq], dtype=np.float32)
    obs = {k: torch.from_numpy(v).float()[None] for k, v in normalize_obs(raw, stats).items()}
    net = model.nets["policy"]
    net.train()
    with torch.no_grad():
        dists = net.forward_train(obs_dict=obs)
        nll = -dists.log_prob(torch.from_numpy(actions)[None]).mean()
    return {**{f"probe/obs/{k}": raw[k] for k in OBS}, "probe/actions": actions, "probe/nll": np.array(float(nll))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--out", required=True, help="folder for epoch_NNNN.npz")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--epochs", type=int, nargs="+", default=[50], help="epochs (100 steps each) to write")
    ap.add_argument("--steps-per-epoch", type=int, default=100)
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--seq", type=int, default=10)
    ap.add_argument("--hidden", type=int, default=100)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--filter-key", default=None)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    import robomimic.utils.file_utils as FileUtils
    import robomimic.utils.obs_utils as ObsUtils
    import robomimic.utils.train_utils as TrainUtils
    from robomimic.algo import algo_factory
    from robomimic.utils.dataset import SequenceDataset
    from torch.utils.data import DataLoader

    ObsUtils.normalize_obs = normalize_obs
    # robomimic's train.py: seeds first, then the config, the dataset, the algo
    np.random.seed(a.seed)
    torch.manual_seed(a.seed)
    cfg = make_config(a.data, a)
    ObsUtils.initialize_obs_utils_with_config(cfg)
    meta = FileUtils.get_shape_metadata_from_dataset(dataset_path=a.data, all_obs_keys=OBS, verbose=False)
    ds = SequenceDataset(hdf5_path=a.data, obs_keys=OBS, dataset_keys=("actions", "rewards", "dones"),
                         seq_length=a.seq, frame_stack=1, pad_seq_length=True, pad_frame_stack=True,
                         hdf5_cache_mode="all", hdf5_use_swmr=True, hdf5_normalize_obs=True,
                         filter_by_attribute=a.filter_key, load_next_obs=False)
    stats = ds.get_obs_normalization_stats()
    loader = DataLoader(ds, batch_size=a.batch, shuffle=True, num_workers=0, drop_last=True)
    model = algo_factory(cfg.algo_name, cfg, obs_key_shapes=meta["all_shapes"], ac_dim=meta["ac_dim"],
                         device=torch.device("cpu"))
    order = list(model.nets["policy"].nets["encoder"].nets["obs"].obs_shapes.keys())
    os.makedirs(a.out, exist_ok=True)
    t0, last = time.perf_counter(), 0.0
    for epoch in range(1, max(a.epochs) + 1):
        log = TrainUtils.run_epoch(model, loader, epoch=epoch, num_steps=a.steps_per_epoch)
        model.on_epoch_end(epoch)
        last = float(log["Loss"])
        if epoch in a.epochs:
            wall = time.perf_counter() - t0
            arrays = {f"w/{k}": v.detach().cpu().numpy() for k, v in model.nets["policy"].state_dict().items()}
            for k in OBS:
                arrays[f"stats/{k}/mean"] = np.asarray(stats[k]["mean"], dtype=np.float32).reshape(-1)
                arrays[f"stats/{k}/std"] = np.asarray(stats[k]["std"], dtype=np.float32).reshape(-1)
            arrays.update(probe(model, a.data, stats, a.seq))
            info = {"robomimic": __import__("robomimic").__version__, "torch": torch.__version__, "seed": a.seed,
                    "epoch": epoch, "global_step": epoch * a.steps_per_epoch, "train_loss": last, "wall_s": wall,
                    "obs_order": order, "samples": len(ds), "threads": a.threads}
            path = os.path.join(a.out, f"epoch_{epoch:04d}.npz")
            tmp = path + ".tmp.npz"
            np.savez(tmp, info=np.array(json.dumps(info)), **arrays)
            os.replace(tmp, path)
            print("SNAPSHOT " + json.dumps({**info, "path": path}), flush=True)


if __name__ == "__main__":
    main()
