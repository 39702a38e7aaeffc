"""The resumable part of a training run, as safetensors (never pickle): raw model weights, the
EMA copy, the optimiser's tensors, and a JSON document with the optimiser's param groups, the
LR schedule's state, counters, elapsed time and the best evaluation so far."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file

from dq_policies.checkpoint import CheckpointError, read_header, save_tensors

__all__ = ["load_train_state", "read_train_state_info", "save_train_state"]

STATE_FORMAT = "dq-train-state"


def save_train_state(path: Path, model: torch.nn.Module, ema: torch.nn.Module | None,
                     optimizer: torch.optim.Optimizer, scheduler: Any, info: dict[str, Any]) -> None:
    tensors = {f"model.{k}": v for k, v in model.state_dict().items()}
    if ema is not None:
        tensors.update({f"ema.{k}": v for k, v in ema.state_dict().items()})
    opt = optimizer.state_dict()
    for pid, st in opt["state"].items():
        for name, v in st.items():
            tensors[f"optim.{pid}.{name}"] = v if torch.is_tensor(v) else torch.tensor(v)
    doc = {"param_groups": opt["param_groups"], "scheduler": scheduler.state_dict() if scheduler else None, **info}
    save_tensors(path, tensors, {"format": STATE_FORMAT, "dq": json.dumps(doc)})


def read_train_state_info(path: Path) -> dict[str, Any]:
    """The JSON document of a training state (config, seed, counters, data hash), no tensor read."""
    meta = read_header(path).get("__metadata__") or {}
    if meta.get("format") != STATE_FORMAT:
        raise CheckpointError(path, "format", f"not a DQ training state (format {meta.get('format')!r})")
    return json.loads(meta["dq"])


def load_train_state(path: Path, model: torch.nn.Module, ema: torch.nn.Module | None,
                     optimizer: torch.optim.Optimizer, scheduler: Any) -> dict[str, Any]:
    """Restore everything in place; returns the JSON document (counters, best, elapsed)."""
    doc = read_train_state_info(path)
    tensors = load_file(str(path))
    dev = next(model.parameters()).device

    def part(prefix: str) -> dict[str, torch.Tensor]:
        return {k[len(prefix):]: v.to(dev) for k, v in tensors.items() if k.startswith(prefix)}

    try:
        model.load_state_dict(part("model."))
        if ema is not None:
            ema.load_state_dict(part("ema."))
    except RuntimeError as e:
        raise CheckpointError(path, "model", f"does not fit this config's model ({e})") from None
    state: dict[int, dict[str, torch.Tensor]] = {}
    for k, v in part("optim.").items():
        pid, name = k.split(".", 1)
        state.setdefault(int(pid), {})[name] = v if name != "step" else v.cpu()
    optimizer.load_state_dict({"state": state, "param_groups": doc["param_groups"]})
    if scheduler is not None and doc.get("scheduler") is not None:
        scheduler.load_state_dict(doc["scheduler"])
    return doc
