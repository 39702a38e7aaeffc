"""The LeRobot 0.4.4 side of bench_train_diffusion.py, run in the isolated LeRobot environment
(tools/lerobot_env.sh; never imports DQ).

    python benchmarks/_lerobot_diffusion.py --input WINDOWS.npz [--threads 1] [--seed 0]

Builds LeRobot's own ``DiffusionPolicy`` on the training windows of WINDOWS.npz (written by
bench_train_diffusion.py from DQ's own window tensors: ``state (N, n_obs, S)``, ``env (N, n_obs,
E)``, ``action (N, horizon, A)``, ``action_is_pad (N, horizon)``, per-feature ``min_*``/``max_*``
and the model sizes), its pre-processor (MIN_MAX normalisation from those stats), the optimizer
and scheduler of its config presets, and an ``accelerate`` CPU ``Accelerator`` as
``lerobot-train`` does. Prints ``READY {json}`` (versions, parameter count), then serves rounds
on stdin: a line ``steps N`` runs N training steps of ``lerobot_train.update_policy`` (each on
a batch of windows drawn at random and put through the pre-processor, like the training loop)
and answers ``ROUND {json}`` with its own wall and process CPU seconds; ``quit`` ends it.
"""

# LeRobot lives only in that isolated environment, not in the project's: its imports cannot resolve here.
# pyright: reportMissingImports=false

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # everything is local; never reach for the hub

import numpy as np  # noqa: E402
import torch  # noqa: E402


def build(data: dict, seed: int, batch: int, total_steps: int):
    import lerobot
    from accelerate import Accelerator
    from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
    from lerobot.policies.diffusion.processor_diffusion import make_diffusion_pre_post_processors
    from lerobot.scripts.lerobot_train import update_policy
    from lerobot.utils.logging_utils import AverageMeter, MetricsTracker

    n, n_obs, s_dim = data["state"].shape
    e_dim, horizon, a_dim = data["env"].shape[2], data["action"].shape[1], data["action"].shape[2]
    cfg = DiffusionConfig(
        n_obs_steps=n_obs, horizon=horizon, n_action_steps=int(data["n_action_steps"]),
        input_features={"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(s_dim,)),
                        "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(e_dim,))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(a_dim,))},
        # LeRobot maps ENV to IDENTITY unless told: min-max it too, as Chi et al. (and DQ) do.
        normalization_mapping={"VISUAL": NormalizationMode.MEAN_STD, "STATE": NormalizationMode.MIN_MAX,
                               "ENV": NormalizationMode.MIN_MAX, "ACTION": NormalizationMode.MIN_MAX},
        down_dims=tuple(int(d) for d in data["down_dims"]), kernel_size=int(data["kernel_size"]),
        n_groups=int(data["n_groups"]), diffusion_step_embed_dim=int(data["step_embed_dim"]),
        num_train_timesteps=int(data["train_steps"]), device="cpu", push_to_hub=False)
    torch.manual_seed(seed)
    policy = DiffusionPolicy(cfg)
    stats = {k: {"min": torch.from_numpy(data[f"min_{k}"]).float(), "max": torch.from_numpy(data[f"max_{k}"]).float()}
             for k in ("observation.state", "observation.environment_state", "action")}
    preprocessor, _ = make_diffusion_pre_post_processors(cfg, dataset_stats=stats)
    optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())
    scheduler = cfg.get_scheduler_preset().build(optimizer, total_steps)
    accelerator = Accelerator(step_scheduler_with_optimizer=False, cpu=True)
    policy, optimizer, scheduler = accelerator.prepare(policy, optimizer, scheduler)
    meters = {k: AverageMeter(k, ":.3f") for k in ("loss", "grad_norm", "lr", "update_s", "dataloading_s")}
    tracker = MetricsTracker(batch, n * horizon, n, meters, accelerator=accelerator)
    tensors = {"observation.state": torch.from_numpy(data["state"]),
               "observation.environment_state": torch.from_numpy(data["env"]),
               "action": torch.from_numpy(data["action"]),
               "action_is_pad": torch.from_numpy(data["action_is_pad"])}
    gen = torch.Generator().manual_seed(seed)
    clip = cfg.get_optimizer_preset().grad_clip_norm

    def steps(k: int) -> float:
        nonlocal tracker
        loss = 0.0
        for _ in range(k):
            idx = torch.randint(0, n, (batch,), generator=gen)
            b = preprocessor({name: t[idx] for name, t in tensors.items()})
            tracker, _ = update_policy(tracker, policy, b, optimizer, clip, accelerator=accelerator, lr_scheduler=scheduler)
            tracker.step()
            loss = float(tracker.loss.val)
        return loss

    info = {"lerobot": lerobot.__version__, "torch": torch.__version__, "threads": torch.get_num_threads(),
            "params": sum(p.numel() for p in policy.parameters()),
            "unet_params": sum(p.numel() for p in policy.diffusion.unet.parameters()),
            "shapes": sorted(list(p.shape) for p in policy.parameters()),
            "global_cond_dim": (s_dim + e_dim) * n_obs, "grad_clip_norm": clip,
            "optimizer": type(optimizer.optimizer if hasattr(optimizer, "optimizer") else optimizer).__name__,
            "ema": hasattr(policy, "update"), "windows": n}
    return steps, info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--input", required=True)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--total-steps", type=int, default=10000, help="length of the cosine schedule")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    data = dict(np.load(a.input))
    steps, info = build(data, a.seed, a.batch, a.total_steps)
    print("READY " + json.dumps(info), flush=True)
    for line in sys.stdin:
        cmd = line.split()
        if not cmd or cmd[0] == "quit":
            break
        k = int(cmd[1])
        t0, c0 = time.perf_counter(), time.process_time()
        loss = steps(k)
        out = {"steps": k, "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "loss": loss}
        print("ROUND " + json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
