"""A ``torch.utils.data.Dataset`` over a view with robomimic ``SequenceDataset`` semantics
(windows, edge padding, pad mask, optional observation normalisation; see
:mod:`dq_datasets.sequences`). Arrays live in memory, so it is safe with ``num_workers > 0``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from dq_datasets.sequences import WindowIndex
from dq_datasets.schema import InvalidIndexError

if TYPE_CHECKING:
    from dq_datasets.views import DatasetView

__all__ = ["SequenceDataset"]


def _to_torch(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _to_torch(v) for k, v in x.items()}
    arr = np.asarray(x)
    return torch.from_numpy(arr.astype(np.float32) if arr.dtype == np.float64 else arr)


class SequenceDataset(Dataset):
    """Item ``i``: ``{"obs": {key: (L, ...)}, "actions": (L, A), "rewards", "dones", "pad_mask"}``
    with ``L = frame_stack - 1 + seq_length``; float arrays as float32 tensors (robomimic casts
    the same way for training). ``obs_normalization_stats`` gives the mean/std used."""

    def __init__(self, view: DatasetView, obs_keys: Sequence[str], seq_length: int = 1,
                 frame_stack: int = 1, **options: bool) -> None:
        """``options``: ``pad_seq_length``, ``pad_frame_stack``, ``normalize_obs``
        (see :meth:`dq_datasets.sequences.WindowIndex.build`)."""
        self.index = WindowIndex.build(view, obs_keys, seq_length, frame_stack, **options)

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, Any]:
        if not -len(self) <= i < len(self):
            raise InvalidIndexError(f"index {i} out of range for {len(self)} samples")
        item = self.index.gather(np.array([i % len(self)]))
        return _to_torch(_first(item))

    def __getitems__(self, indices: list[int]) -> list[dict[str, Any]]:
        """Batched fetch (used by DataLoader's auto-batching): one gather for the whole batch."""
        batch = _to_torch(self.index.gather(np.asarray(indices)))
        return [_pick(batch, j) for j in range(len(indices))]

    @property
    def obs_normalization_stats(self) -> dict[str, dict[str, np.ndarray]] | None:
        mean, std = self.index.obs_mean, self.index.obs_std
        if mean is None or std is None:
            return None
        return {k: {"mean": mean[k], "std": std[k]} for k in self.index.obs}


def _first(item: dict[str, Any]) -> dict[str, Any]:
    return {k: _first(v) if isinstance(v, dict) else v[0] for k, v in item.items()}


def _pick(batch: dict[str, Any], j: int) -> dict[str, Any]:
    return {k: _pick(v, j) if isinstance(v, dict) else v[j] for k, v in batch.items()}
