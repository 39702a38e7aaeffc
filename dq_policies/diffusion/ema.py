"""Exponential moving average of a model's weights with the warm-up decay of Diffusion Policy
(Chi et al. 2023; the schedule of Karras-style "power" EMA): after ``k`` optimiser steps the
decay is ``1 - (1 + k) ** -power``, clipped to ``[0, max_decay]`` (0 at the first step).

Written here (a few lines) rather than taken from ``diffusers.training_utils.EMAModel`` because
that class changed its constructor across releases (robomimic's Diffusion Policy breaks on it),
and the averaged copy must save and resume with the rest of our training state.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

__all__ = ["EMA", "ema_decay"]


def ema_decay(step: int, power: float = 0.75, max_decay: float = 0.9999) -> float:
    """Decay used for the update after optimiser step ``step`` (1-based)."""
    k = step - 1
    if k <= 0:
        return 0.0
    return min(max(1.0 - (1.0 + k) ** -power, 0.0), max_decay)


class EMA:
    """``EMA(model)`` holds a frozen copy; ``update(model, step)`` after every optimiser step."""

    def __init__(self, model: nn.Module, power: float = 0.75, max_decay: float = 0.9999) -> None:
        self.module = copy.deepcopy(model).eval().requires_grad_(False)
        self.power, self.max_decay = power, max_decay

    @torch.no_grad()
    def update(self, model: nn.Module, step: int) -> None:
        d = ema_decay(step, self.power, self.max_decay)
        for avg, p in zip(self.module.parameters(), model.parameters()):
            avg.mul_(d).add_(p.detach(), alpha=1.0 - d)
        for avg_b, b in zip(self.module.buffers(), model.buffers()):
            avg_b.copy_(b)
