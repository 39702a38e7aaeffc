"""The 1-D temporal convolutional UNet of Diffusion Policy (Chi et al. 2023, section 3.3 and
appendix), written from the paper's description.

Input: a noisy action sequence ``(B, T, A)``; output: the predicted noise of the same shape.
Convolutions run over time with the action dimensions as channels. Each residual block is two
``Conv1d -> GroupNorm -> Mish`` blocks; between them a FiLM layer scales and shifts every channel
from the conditioning vector (a sinusoidal embedding of the diffusion step, passed through a small
MLP, concatenated with the flattened observation window). The encoder halves the time axis after
each level but the last; the decoder mirrors it with skip connections.
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import nn

__all__ = ["ConditionalUnet1D"]


class SinusoidalEmbedding(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / max(half - 1, 1))
        arg = t.float()[:, None] * freqs[None, :]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


def conv_block(c_in: int, c_out: int, kernel: int, groups: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(groups, c_out), nn.Mish())


class FiLMResidualBlock(nn.Module):
    """Two conv blocks; FiLM (per-channel scale and bias from ``cond``) after the first."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, groups: int) -> None:
        super().__init__()
        self.first = conv_block(c_in, c_out, kernel, groups)
        self.second = conv_block(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.first(x)
        scale, bias = self.film(cond)[:, :, None].chunk(2, dim=1)
        h = self.second(scale * h + bias)
        return h + self.skip(x)


class ConditionalUnet1D(nn.Module):
    def __init__(self, action_dim: int, cond_dim: int, down_dims: tuple[int, ...] = (256, 512, 1024),
                 kernel_size: int = 5, n_groups: int = 8, step_embed_dim: int = 256) -> None:
        super().__init__()
        self.step_encoder = nn.Sequential(
            SinusoidalEmbedding(step_embed_dim), nn.Linear(step_embed_dim, 4 * step_embed_dim), nn.Mish(),
            nn.Linear(4 * step_embed_dim, step_embed_dim))
        c = step_embed_dim + cond_dim
        dims = [action_dim, *down_dims]
        levels = list(itertools.pairwise(dims))

        def block(a: int, b: int) -> FiLMResidualBlock:
            return FiLMResidualBlock(a, b, c, kernel_size, n_groups)

        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(levels):
            last = i == len(levels) - 1
            self.down.append(nn.ModuleList([block(a, b), block(b, b),
                                            nn.Conv1d(b, b, 3, stride=2, padding=1) if not last else nn.Identity()]))
        self.mid = nn.ModuleList([block(dims[-1], dims[-1]), block(dims[-1], dims[-1])])
        self.up = nn.ModuleList()
        for a, b in reversed(levels[1:]):  # every decoder level doubles the time axis back
            self.up.append(nn.ModuleList([block(2 * b, a), block(a, a), nn.ConvTranspose1d(a, a, 4, stride=2, padding=1)]))
        self.final = nn.Sequential(conv_block(down_dims[0], down_dims[0], kernel_size, n_groups),
                                   nn.Conv1d(down_dims[0], action_dim, 1))

    def forward(self, x: torch.Tensor, timestep: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """``x (B, T, A)``, ``timestep (B,)`` ints, ``cond (B, cond_dim)`` -> ``(B, T, A)``."""
        g = torch.cat([self.step_encoder(timestep), cond], dim=-1)
        h = x.transpose(1, 2)
        skips = []
        for b1, b2, down in self.down:  # type: ignore[misc]
            h = b2(b1(h, g), g)
            skips.append(h)
            h = down(h)
        for m in self.mid:
            h = m(h, g)
        for b1, b2, up in self.up:  # type: ignore[misc]
            h = torch.cat([h, skips.pop()], dim=1)
            h = up(b2(b1(h, g), g))
        return self.final(h).transpose(1, 2)
