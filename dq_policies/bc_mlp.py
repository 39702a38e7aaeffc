"""BC-MLP: a feed-forward policy from one observation frame to one action, L2 loss, ``tanh``
output (robomimic's plain ``bc``). Meant for quick checks of the data and evaluation path."""

from __future__ import annotations

import torch
from torch import nn

from dq_policies.base import Actor, BatchWindows, NormStats, PolicyModel, mlp
from dq_policies.config import BCMLPModel

__all__ = ["BCMLP"]


class BCMLP(PolicyModel):
    def __init__(self, cfg: BCMLPModel, obs_dim: int, action_dim: int, stats: NormStats,
                 normalize_obs: bool = False) -> None:
        super().__init__(obs_dim, action_dim, stats, normalize_obs)
        self.cfg = cfg
        self.trunk, width = mlp(cfg.hidden, obs_dim)
        self.head = nn.Linear(width, action_dim)

    @staticmethod
    def window(model_cfg: BCMLPModel) -> tuple[int, int]:
        return 1, 1

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.head(self.trunk(self.features(obs))))

    def loss(self, batch: BatchWindows, generator: torch.Generator | None = None) -> torch.Tensor:
        return ((self(batch.obs) - batch.actions) ** 2).sum(-1).mean()

    def actor(self) -> Actor:
        return _MLPActor(self)


class _MLPActor(Actor):
    def __init__(self, model: BCMLP) -> None:
        self.model = model

    def reset(self, n: int, generators: list[torch.Generator]) -> None:
        pass

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        return self.model(obs)
