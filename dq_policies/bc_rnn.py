"""BC-RNN with a Gaussian-mixture head (Mandlekar et al. 2021, robomimic's ``bc_rnn`` defaults).

An LSTM (2 x 400) runs over a window of ``seq_length`` (10) flat observation frames; at every
step a head gives a mixture of ``gmm_modes`` (5) diagonal Gaussians over the action: means
bounded by ``tanh``, scales ``softplus(x) + min_std``, mixture logits. Training minimises the
negative log-likelihood of the demonstrated action at every step of the window. At rollout the
hidden state is carried from step to step and reset every ``seq_length`` steps (robomimic's
``rnn_horizon``); with ``low_noise_eval`` the scales are set to ``min_std`` so a sample is
(almost) the mean of a sampled mode. The distribution arithmetic is torch.distributions'
(``MixtureSameFamily``), the library every GMM head in the field builds on.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torch.distributions import Categorical, Independent, MixtureSameFamily, Normal

from dq_policies.base import Actor, BatchWindows, NormStats, PolicyModel, mlp, rows_rand, rows_randn
from dq_policies.config import BCRNNModel

__all__ = ["BCRNN"]


class BCRNN(PolicyModel):
    def __init__(self, cfg: BCRNNModel, obs_dim: int, action_dim: int, stats: NormStats,
                 normalize_obs: bool = False) -> None:
        super().__init__(obs_dim, action_dim, stats, normalize_obs)
        self.cfg = cfg
        self.rnn = nn.LSTM(obs_dim, cfg.rnn_hidden, cfg.rnn_layers, batch_first=True)
        self.trunk, width = mlp(cfg.actor_layers, cfg.rnn_hidden)
        k = cfg.gmm_modes
        self.mean_head = nn.Linear(width, k * action_dim)
        self.scale_head = nn.Linear(width, k * action_dim)
        self.logit_head = nn.Linear(width, k)

    @staticmethod
    def window(model_cfg: BCRNNModel) -> tuple[int, int]:
        return model_cfg.seq_length, 1

    def distribution(self, h: torch.Tensor, low_noise: bool = False) -> MixtureSameFamily:
        """The action distribution for LSTM outputs ``h (..., H)``."""
        z = self.trunk(h)
        shape = (*z.shape[:-1], self.cfg.gmm_modes, self.action_dim)
        means = torch.tanh(self.mean_head(z)).reshape(shape)
        if low_noise:
            scales = torch.full_like(means, self.cfg.min_std)
        else:
            scales = F.softplus(self.scale_head(z)).reshape(shape) + self.cfg.min_std
        comp = Independent(Normal(means, scales), 1)
        return MixtureSameFamily(Categorical(logits=self.logit_head(z)), comp)

    def forward(self, obs: torch.Tensor, hidden: tuple[torch.Tensor, torch.Tensor] | None = None):
        """``obs (B, L, D)`` raw -> (LSTM outputs ``(B, L, H)``, new hidden state)."""
        return self.rnn(self.features(obs), hidden)

    def loss(self, batch: BatchWindows, generator: torch.Generator | None = None) -> torch.Tensor:
        h, _ = self(batch.obs)
        return -self.distribution(h).log_prob(batch.actions).mean()

    def actor(self) -> Actor:
        return _RNNActor(self)


def _sample(dist: MixtureSameFamily, generators: list[torch.Generator]) -> torch.Tensor:
    """A sample drawn with ``generators`` (torch.distributions' ``sample`` takes none; see
    :func:`~dq_policies.base.rows_randn`): a mode by inverse-CDF on the mixture weights, then that
    component's Gaussian."""
    probs = dist.mixture_distribution.probs                       # (n, K)
    u = rows_rand((*probs.shape[:-1], 1), generators, probs.device)
    mode = torch.searchsorted(probs.cumsum(-1), u).clamp(max=probs.shape[-1] - 1)  # (n, 1)
    comp = dist.component_distribution
    normal = comp.base_dist if isinstance(comp, Independent) else comp
    if not isinstance(normal, Normal):  # pragma: no cover - distribution() builds Independent(Normal)
        raise TypeError(f"expected Gaussian mixture components, got {type(normal).__name__}")
    idx = mode[..., None].expand(*mode.shape, normal.loc.shape[-1])
    loc = normal.loc.gather(-2, idx).squeeze(-2)
    scale = normal.scale.gather(-2, idx).squeeze(-2)
    eps = rows_randn(tuple(loc.shape), generators, loc.device)
    return loc + scale * eps


class _RNNActor(Actor):
    def __init__(self, model: BCRNN) -> None:
        self.model = model
        self.hidden: tuple[torch.Tensor, torch.Tensor] | None = None
        self.count = 0
        self.generators: list[torch.Generator] | None = None

    def reset(self, n: int, generators: list[torch.Generator]) -> None:
        self.hidden, self.count, self.generators = None, 0, generators

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        if self.generators is None:
            raise RuntimeError("reset() the actor before act()")
        if self.count % self.model.cfg.seq_length == 0:
            self.hidden = None                                     # robomimic: reset every rnn_horizon steps
        self.count += 1
        h, self.hidden = self.model(obs[:, None, :], self.hidden)
        dist = self.model.distribution(h[:, 0], low_noise=self.model.cfg.low_noise_eval)
        return _sample(dist, self.generators)
