"""The robomimic 0.3.0 side of bench_train.py, run in its own environment (never imports DQ).

Prints one JSON object: gradient steps/s of robomimic's own BC-RNN-GMM trainer
(``algo_factory`` + ``TrainUtils.run_epoch``) and samples/s of its ``SequenceDataset`` with
``hdf5_cache_mode="all"`` through a DataLoader. Only robomimic's config, algo, dataset and train
utilities are imported (its robosuite env module imports mujoco_py, which is not installed).
"""

# robomimic lives in that other environment, not in the project's: its imports cannot resolve here.
# pyright: reportMissingImports=false

from __future__ import annotations

import argparse
import json
import tempfile
import time

import torch

OBS = ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]


def make_config(data: str, hidden: int, batch: int):
    from robomimic.config import config_factory

    c = config_factory("bc")
    with c.unlocked():
        c.train.data = data
        c.train.output_dir = tempfile.mkdtemp(prefix="robomimic_bench_")
        c.train.batch_size = batch
        c.train.seq_length = 10
        c.train.frame_stack = 1
        c.train.hdf5_cache_mode = "all"
        c.train.hdf5_filter_key = None
        c.train.num_data_workers = 0
        c.train.cuda = False
        c.algo.optim_params.policy.learning_rate.initial = 1e-4
        c.algo.actor_layer_dims = ()
        c.algo.gmm.enabled = True
        c.algo.gmm.num_modes = 5
        c.algo.rnn.enabled = True
        c.algo.rnn.horizon = 10
        c.algo.rnn.hidden_dim = hidden
        c.algo.rnn.num_layers = 2
        c.observation.modalities.obs.low_dim = list(OBS)
        c.observation.modalities.obs.rgb = []
    return c


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--hidden", type=int, nargs="+", default=[100, 400])
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--load-batches", type=int, default=200)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    import robomimic.utils.file_utils as FileUtils
    import robomimic.utils.obs_utils as ObsUtils
    import robomimic.utils.train_utils as TrainUtils
    from robomimic.algo import algo_factory
    from robomimic.utils.dataset import SequenceDataset
    from torch.utils.data import DataLoader

    out = {"robomimic": __import__("robomimic").__version__, "torch": torch.__version__, "threads": a.threads}
    # data loading: SequenceDataset, hdf5_cache_mode="all", as robomimic's train script builds it
    t = time.perf_counter()
    ds = SequenceDataset(hdf5_path=a.data, obs_keys=OBS, dataset_keys=("actions", "rewards", "dones"),
                         seq_length=10, frame_stack=1, pad_seq_length=True, pad_frame_stack=True,
                         hdf5_cache_mode="all", hdf5_use_swmr=True, load_next_obs=False)
    out["dataset_build_s"] = time.perf_counter() - t
    out["dataset_samples"] = len(ds)
    loader = DataLoader(ds, batch_size=a.batch, shuffle=True, num_workers=0, drop_last=True)
    it = iter(loader)
    next(it)
    t = time.perf_counter()
    n = 0
    for _ in range(a.load_batches):
        try:
            b = next(it)
        except StopIteration:
            it = iter(loader)
            b = next(it)
        n += b["actions"].shape[0]
    out["load_samples_per_s"] = n / (time.perf_counter() - t)

    # training: algo_factory + run_epoch, robomimic's own loop
    for hidden in a.hidden:
        cfg = make_config(a.data, hidden, a.batch)
        ObsUtils.initialize_obs_utils_with_config(cfg)
        meta = FileUtils.get_shape_metadata_from_dataset(dataset_path=a.data, all_obs_keys=OBS, verbose=False)
        torch.manual_seed(0)
        model = algo_factory(cfg.algo_name, cfg, obs_key_shapes=meta["all_shapes"], ac_dim=meta["ac_dim"],
                             device=torch.device("cpu"))
        TrainUtils.run_epoch(model, loader, epoch=1, num_steps=3)  # warm-up
        t = time.perf_counter()
        log = TrainUtils.run_epoch(model, loader, epoch=1, num_steps=a.steps)
        dt = time.perf_counter() - t
        out[f"train_steps_per_s_h{hidden}"] = a.steps / dt
        out[f"train_loss_h{hidden}"] = log.get("Loss")
        out[f"params_h{hidden}"] = sum(p.numel() for p in model.nets.parameters())
    print("RESULT " + json.dumps(out))


if __name__ == "__main__":
    main()
