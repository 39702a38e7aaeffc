"""Diffusion Policy on low-dim observations (Chi et al. 2023), CNN variant.

A training sample is a window of ``prediction_horizon`` (16) frames starting ``obs_horizon - 1``
steps before ``t``: the first ``obs_horizon`` (2) observations condition the UNet (flattened,
FiLM), and the noise of all 16 actions is predicted (DDPM, 100 steps, ``squaredcos_cap_v2``,
epsilon prediction, clipped samples; the schedulers are ``diffusers``'). Actions are scaled to
``[-1, 1]`` with the training set's per-dimension min and max, observations likewise.

At rollout the actor keeps the last ``obs_horizon`` observations (the first one repeated at the
start of an episode) and a queue of ``action_horizon`` (8) actions: when the queue is empty it
denoises a new 16-step sequence (DDPM, or DDIM with fewer steps; the actor builds its inference
scheduler once) and queues steps ``obs_horizon - 1 ... obs_horizon - 2 + action_horizon`` of it.
"""

from __future__ import annotations

from collections import deque

import torch
import torch.nn.functional as F
from diffusers.schedulers.scheduling_ddim import DDIMScheduler
from diffusers.schedulers.scheduling_ddpm import DDPMScheduler

from dq_policies.base import Actor, BatchWindows, NormStats, PolicyModel, rows_randn
from dq_policies.config import DiffusionModel
from dq_policies.diffusion.unet import ConditionalUnet1D

__all__ = ["DiffusionPolicy"]

RANGE_EPS = 1e-4  # a dimension that never moves is mapped to 0 instead of dividing by zero


def make_scheduler(cfg: DiffusionModel, kind: str = "ddpm") -> DDPMScheduler | DDIMScheduler:
    cls = DDIMScheduler if kind == "ddim" else DDPMScheduler
    return cls(num_train_timesteps=cfg.train_steps, beta_schedule="squaredcos_cap_v2",
               clip_sample=True, prediction_type="epsilon")


class DiffusionPolicy(PolicyModel):
    def __init__(self, cfg: DiffusionModel, obs_dim: int, action_dim: int, stats: NormStats,
                 normalize_obs: bool = True) -> None:
        super().__init__(obs_dim, action_dim, stats, normalize_obs)
        self.cfg = cfg
        self.unet = ConditionalUnet1D(action_dim, cfg.obs_horizon * obs_dim, cfg.down_dims, cfg.kernel_size,
                                      cfg.n_groups, cfg.step_embed_dim)
        self.noise_scheduler = make_scheduler(cfg)

    @staticmethod
    def window(model_cfg: DiffusionModel) -> tuple[int, int]:
        return model_cfg.prediction_horizon - model_cfg.obs_horizon + 1, model_cfg.obs_horizon

    # ---- scaling to [-1, 1] (Chi et al. normalise low-dim obs and actions by min/max)
    def features(self, obs: torch.Tensor) -> torch.Tensor:
        if not self.normalize_obs:
            return obs
        return _to_unit(obs, self.obs_min, self.obs_max)

    def scale_actions(self, a: torch.Tensor) -> torch.Tensor:
        return _to_unit(a, self.act_min, self.act_max)

    def unscale_actions(self, a: torch.Tensor) -> torch.Tensor:
        span = (self.act_max - self.act_min).clamp(min=RANGE_EPS)
        return (a.clamp(-1, 1) + 1) / 2 * span + self.act_min

    def condition(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs (B, obs_horizon, D)`` raw -> the flat conditioning vector."""
        return self.features(obs).flatten(1)

    def loss(self, batch: BatchWindows, generator: torch.Generator | None = None) -> torch.Tensor:
        cond = self.condition(batch.obs[:, : self.cfg.obs_horizon])
        x0 = self.scale_actions(batch.actions)
        dev = x0.device
        noise = torch.randn(x0.shape, generator=generator, device=dev)
        t = torch.randint(0, self.cfg.train_steps, (x0.shape[0],), generator=generator, device=dev)
        noisy = self.noise_scheduler.add_noise(x0, noise, t)  # type: ignore[arg-type]
        return F.mse_loss(self.unet(noisy, t, cond), noise)

    def inference_scheduler(self) -> DDPMScheduler | DDIMScheduler:
        """The configured sampler (DDPM or DDIM) with its inference timesteps set."""
        sched = make_scheduler(self.cfg, self.cfg.inference)
        sched.set_timesteps(self.cfg.inference_steps)
        return sched

    @torch.no_grad()
    def sample(self, obs: torch.Tensor, generators: list[torch.Generator],
               sched: DDPMScheduler | DDIMScheduler | None = None) -> torch.Tensor:
        """Denoise an action sequence ``(n, prediction_horizon, A)`` in env units; ``generators``
        one shared or one per row (:func:`~dq_policies.base.rows_randn`); ``sched`` an
        :meth:`inference_scheduler` to reuse (built here when ``None``)."""
        cfg = self.cfg
        sched = sched if sched is not None else self.inference_scheduler()
        cond = self.condition(obs)
        x = rows_randn((obs.shape[0], cfg.prediction_horizon, self.action_dim), generators, obs.device)
        # diffusers draws a batch's step noise from a list of generators row by row, like rows_randn.
        gen: torch.Generator | list[torch.Generator] = generators[0] if len(generators) == 1 else generators
        for t in sched.timesteps:
            eps = self.unet(x, t.expand(x.shape[0]).to(x.device), cond)
            x = sched.step(eps, t, x, generator=gen).prev_sample  # type: ignore[union-attr, arg-type]
        return self.unscale_actions(x)

    def actor(self) -> Actor:
        return _DiffusionActor(self)


def _to_unit(x: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    span = (hi - lo).clamp(min=RANGE_EPS)
    return (x - lo) / span * 2 - 1


class _DiffusionActor(Actor):
    def __init__(self, model: DiffusionPolicy) -> None:
        self.model = model
        self.history: deque[torch.Tensor] = deque(maxlen=model.cfg.obs_horizon)
        self.queue: deque[torch.Tensor] = deque()
        self.generators: list[torch.Generator] | None = None
        self.scheduler = model.inference_scheduler()

    def reset(self, n: int, generators: list[torch.Generator]) -> None:
        self.history.clear()
        self.queue.clear()
        self.generators = generators

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        if self.generators is None:
            raise RuntimeError("reset() the actor before act()")
        cfg = self.model.cfg
        while len(self.history) < cfg.obs_horizon:
            self.history.append(obs)          # episode start: repeat the first observation
        self.history.append(obs)
        if not self.queue:
            seq = self.model.sample(torch.stack(list(self.history), dim=1), self.generators, self.scheduler)
            start = cfg.obs_horizon - 1
            self.queue.extend(seq[:, start + i] for i in range(cfg.action_horizon))
        return self.queue.popleft()
