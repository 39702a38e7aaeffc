"""Policy checkpoints: safetensors weights with the JSON metadata in the safetensors header.

A checkpoint is one ``.safetensors`` file. Its tensors are the inference model's ``state_dict``
(for Diffusion Policy the EMA weights), normalisation buffers included. Its header's
``__metadata__`` holds ``format`` (``"dq-policy"``), ``format_version`` and ``dq``, a JSON
document with everything needed to rebuild and judge the policy: ``algo``, ``config`` (the full
:class:`~dq_policies.config.PolicyConfig`), ``obs_keys``, ``obs_dims``, ``action_dim``,
``normalization``, ``dataset`` (source files, description, demo names, content hash, validation
split), ``env_args`` (the dataset's JSON string, to rebuild the env), ``seed``, ``epoch``,
``global_step``, ``losses``, ``project_version`` and ``torch_version``.

Loading never unpickles: the header is parsed as JSON here before ``safetensors`` reads the
tensors, so a truncated file, another format (a ``torch.save`` pickle or zip), unknown tensors,
or a model made for other observation keys or action size raise a :class:`CheckpointError`
naming the file and the field, and no code from the file ever runs.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from dq_datasets.atomic import atomic_file
from dq_errors import UnreadableInput
from dq_policies.base import NormStats, PolicyModel
from dq_policies.config import ConfigError, PolicyConfig, config_from_dict
from dq_policies.protocol import Policy, PolicyError, Seeds, row_seeds

__all__ = [
    "FORMAT", "FORMAT_VERSION", "CheckpointError", "CheckpointMismatch", "CheckpointPolicy",
    "load_checkpoint_policy", "read_checkpoint", "read_header", "read_metadata", "save_checkpoint", "save_tensors",
]

FORMAT = "dq-policy"
FORMAT_VERSION = "1"
MAX_HEADER = 64 * 1024 * 1024
ALLOWED_DTYPES = {"F64", "F32", "F16", "BF16", "I64", "I32", "I16", "I8", "U8", "BOOL"}


class CheckpointError(PolicyError, UnreadableInput):
    """A checkpoint file cannot be used: truncated, not a DQ checkpoint, or inconsistent."""

    def __init__(self, path: str | Path, field: str, problem: str) -> None:
        self.path, self.field = str(path), field
        super().__init__(f"{path}: {field}: {problem}")


class CheckpointMismatch(CheckpointError):
    """A valid checkpoint made for other observation keys or another action size."""


# ---------------------------------------------------------------------------- writing
def save_tensors(path: Path, tensors: Mapping[str, torch.Tensor], metadata: Mapping[str, str]) -> None:
    """An atomic safetensors write (temp file in the same folder, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as tmp:
        tmp.touch(mode=0o600)  # checkpoints are private to their owner
        save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, tmp, metadata=dict(metadata))


def save_checkpoint(path: str | Path, model: PolicyModel, meta: Mapping[str, Any]) -> Path:
    """Write ``model``'s weights and ``meta`` (JSON-able) as a policy checkpoint."""
    path = Path(path)
    save_tensors(path, model.state_dict(), {"format": FORMAT, "format_version": FORMAT_VERSION,
                                             "dq": json.dumps(meta)})
    return path


# ---------------------------------------------------------------------------- reading
def read_header(path: Path) -> dict[str, Any]:
    """The safetensors header, parsed and checked against the file's size (no tensor read)."""
    if not path.is_file():
        raise CheckpointError(path, "file", "no such file")
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(9)
        n = int.from_bytes(head[:8], "little") if len(head) >= 8 else -1
        if not (0 < n <= min(MAX_HEADER, size - 8) and head[8:9] == b"{"):
            if head[:1] == b"\x80" and head[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05"):
                raise CheckpointError(path, "format", "a Python pickle (torch.save?); refused, nothing was unpickled")
            if head[:4] == b"PK\x03\x04":
                raise CheckpointError(path, "format", "a zip archive (torch.save); refused, nothing was unpickled")
            if len(head) < 9:
                raise CheckpointError(path, "header", f"truncated: {size} bytes, no safetensors header")
            if head[8:9] == b"{" and n <= MAX_HEADER:
                raise CheckpointError(path, "header", f"truncated: header of {n} bytes in a {size}-byte file")
            raise CheckpointError(path, "format", "not a safetensors file (no JSON header)")
        f.seek(8)
        raw = f.read(n)
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(path, "header", f"not a safetensors JSON header ({e})") from None
    if not isinstance(header, dict):
        raise CheckpointError(path, "header", "not a safetensors JSON header")
    data_len = size - 8 - n
    for name, info in header.items():
        if name == "__metadata__":
            continue
        if not isinstance(info, dict) or info.get("dtype") not in ALLOWED_DTYPES:
            raise CheckpointError(path, f"tensor {name!r}", f"unsupported entry {str(info)[:80]}")
        end = info.get("data_offsets", [0, 0])[1]
        if not isinstance(end, int) or end > data_len:
            raise CheckpointError(path, f"tensor {name!r}", f"truncated: data ends at {end}, file holds {data_len}")
    return header


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The ``dq`` metadata of a checkpoint (JSON), after checking the format; reads no tensor."""
    path = Path(path)
    meta = read_header(path).get("__metadata__") or {}
    if meta.get("format") != FORMAT:
        raise CheckpointError(path, "format", f"not a DQ policy checkpoint (format {meta.get('format')!r}, "
                                              f"expected {FORMAT!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(path, "format_version", f"{meta.get('format_version')!r} is not supported "
                                                      f"(this DQ reads {FORMAT_VERSION!r})")
    try:
        doc = json.loads(meta["dq"])
    except (KeyError, TypeError, json.JSONDecodeError) as e:
        raise CheckpointError(path, "dq", f"metadata missing or not JSON ({e})") from None
    if not isinstance(doc, dict):
        raise CheckpointError(path, "dq", "metadata is not a JSON object")
    return doc


def _field(path: Path, doc: Mapping[str, Any], key: str, kind: type | tuple[type, ...]) -> Any:
    if key not in doc:
        raise CheckpointError(path, key, "missing from the metadata")
    if not isinstance(doc[key], kind):
        raise CheckpointError(path, key, f"expected {kind}, got {type(doc[key]).__name__}")
    return doc[key]


def read_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> tuple[PolicyModel, dict[str, Any]]:
    """The model (eval mode, on ``device``) and the metadata of a checkpoint."""
    from dq_policies.algos import build_model

    path = Path(path)
    doc = read_metadata(path)
    try:
        cfg = config_from_dict(_field(path, doc, "config", dict), source=f"{path}: config")
    except ConfigError as e:
        raise CheckpointError(path, "config", str(e)) from None
    obs_dims = _field(path, doc, "obs_dims", dict)
    action_dim = _field(path, doc, "action_dim", int)
    if list(obs_dims) != list(cfg.obs_keys) or not all(isinstance(v, int) and v > 0 for v in obs_dims.values()):
        raise CheckpointError(path, "obs_dims", f"{obs_dims} does not match config obs_keys {list(cfg.obs_keys)}")
    obs_dim = sum(obs_dims.values())
    model = build_model(cfg, obs_dim, action_dim, NormStats.neutral(obs_dim, action_dim))
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError) as e:
        raise CheckpointError(path, "tensors", f"unreadable ({e})") from None
    expected = model.state_dict()
    missing, unknown = sorted(set(expected) - set(tensors)), sorted(set(tensors) - set(expected))
    if missing or unknown:
        raise CheckpointError(path, "tensors", f"do not match a {cfg.algo} model: missing {missing[:5]}, "
                                               f"unknown {unknown[:5]}")
    for k, v in expected.items():
        if tuple(tensors[k].shape) != tuple(v.shape) or tensors[k].dtype != v.dtype:
            raise CheckpointError(path, f"tensor {k!r}", f"shape {tuple(tensors[k].shape)} {tensors[k].dtype}, "
                                                         f"the model needs {tuple(v.shape)} {v.dtype} "
                                                         f"(obs_dims {obs_dims}, action_dim {action_dim})")
    model.load_state_dict(tensors)
    return model.to(device).eval(), doc


# ---------------------------------------------------------------------------- as a policy
class CheckpointPolicy(Policy):
    """A checkpoint as a :class:`~dq_policies.protocol.Policy` (BC-RNN resets its hidden state
    every ``seq_length`` steps; Diffusion keeps an observation history and an action queue)."""

    def __init__(self, model: PolicyModel, metadata: dict[str, Any], path: Path,
                 device: str | torch.device = "cpu") -> None:
        self.model, self.metadata, self.path = model, metadata, path
        self.device = torch.device(device)
        self.obs_dims: dict[str, int] = dict(metadata["obs_dims"])
        self.obs_keys = tuple(self.obs_dims)
        self.action_dim = int(metadata["action_dim"])
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        self.policy_id = f"{path}#sha256:{digest[:16]}"
        self._actor = model.actor()
        self._n: int | None = None

    @property
    def config(self) -> PolicyConfig:
        return config_from_dict(self.metadata["config"])

    @property
    def env_args(self) -> dict[str, Any] | None:
        """The training dataset's env_args (robomimic's), to rebuild the env for evaluation."""
        raw = self.metadata.get("env_args")
        return json.loads(raw) if raw else None

    def __repr__(self) -> str:
        return f"CheckpointPolicy({self.metadata.get('algo')}, epoch {self.metadata.get('epoch')}, {self.path})"

    def reset(self, *, seed: Seeds = None, env: Any | None = None, n: int = 1) -> None:
        gens = []
        for s in row_seeds(seed, n, self.policy_id):
            g = torch.Generator(device=self.device)
            if s is None:
                g.seed()
            else:
                g.manual_seed(s)
            gens.append(g)
        self._actor.reset(n, gens)
        self._n = n

    def _flat(self, obs: Mapping[str, Any], n: int) -> torch.Tensor:
        parts = []
        for k in self.obs_keys:
            if k not in obs:
                raise PolicyError(f"{self.path}: observation has no key {k!r} (the policy needs {list(self.obs_keys)})")
            v = np.asarray(obs[k], dtype=np.float32).reshape(n, -1) if np.size(obs[k]) == n * self.obs_dims[k] else None
            if v is None:
                raise PolicyError(f"{self.path}: observation {k!r} has shape {np.shape(obs[k])}, "
                                  f"the policy needs {self.obs_dims[k]} values per env for {n} env(s)")
            parts.append(v)
        return torch.from_numpy(np.concatenate(parts, axis=1)).to(self.device)

    def act_batch(self, obs: Mapping[str, Any]) -> np.ndarray:
        if self._n is None:
            raise PolicyError(f"{self.path}: call reset() before act()")
        with torch.no_grad():
            a = self._actor.act(self._flat(obs, self._n))
        return a.detach().cpu().numpy().astype(np.float64)

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        if self._n != 1:
            raise PolicyError(f"{self.path}: act() needs reset(n=1); use act_batch for n={self._n}")
        return self.act_batch({k: np.asarray(obs[k])[None] for k in self.obs_keys if k in obs})[0]


def load_checkpoint_policy(path: str | Path, device: str | torch.device = "cpu", *,
                           obs_keys: Sequence[str] | None = None, action_dim: int | None = None) -> CheckpointPolicy:
    """Load a checkpoint as a policy. ``obs_keys`` / ``action_dim``, when given (an env's), must
    match the checkpoint's, else :class:`CheckpointMismatch`."""
    path = Path(path)
    model, doc = read_checkpoint(path, device)
    if obs_keys is not None and not set(doc["obs_dims"]) <= set(obs_keys):
        raise CheckpointMismatch(path, "obs_keys", f"the policy needs {list(doc['obs_dims'])}, "
                                                   f"the env gives {list(obs_keys)}")
    if action_dim is not None and action_dim != doc["action_dim"]:
        raise CheckpointMismatch(path, "action_dim", f"the policy gives {doc['action_dim']}-d actions, "
                                                     f"the env takes {action_dim}")
    return CheckpointPolicy(model, doc, path, device)
