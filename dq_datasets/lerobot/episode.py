"""Per-episode preparation of an export: read one demo as the plan says, check it, convert it.

:func:`make_plan` (:mod:`.plan`) decides the columns from metadata only; this module does the
per-demo work against that plan: :func:`read_episode` reads the arrays (bulk reads, see
:class:`~dq_datasets.hdf5.bulk.DemoReads`) and refuses a demo that differs from the plan or that
import would reject; :func:`frame_columns` and :func:`sidecar_steps` turn it into the LeRobot
data columns and the sidecar's per-step arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dq_datasets.hdf5.bulk import DemoReads
from dq_datasets.hdf5.layout import is_finite
from dq_datasets.lerobot.plan import Plan
from dq_datasets.schema import MalformedDatasetError, MissingFieldError

__all__ = ["EpisodeArrays", "read_episode", "frame_columns", "sidecar_steps"]

_REQUIRED = ("actions", "rewards", "dones")


@dataclass(frozen=True)
class EpisodeArrays:
    """One demo as read for export: ``n`` steps; ``fields`` holds actions, rewards, dones and the
    plan's optional per-step fields the demo has; ``next_obs`` is empty when the demo has none."""

    demo: str
    n: int
    obs: dict[str, np.ndarray]
    next_obs: dict[str, np.ndarray]
    fields: dict[str, np.ndarray]


def read_episode(reads: DemoReads, plan: Plan, demo: str) -> EpisodeArrays:
    """Read ``demo`` whole and check it against ``plan`` (keys, lengths, dtypes, shapes, 0/1 dones,
    no NaN/Inf); :class:`MalformedDatasetError` lists every problem, naming file, demo and the
    first problem's field."""
    path = reads.path
    members = reads.members(demo)
    names = [*_REQUIRED, *(f for f in plan.steps if not f.startswith("obs/") and f not in _REQUIRED and f in members.names)]
    obs_names = [f"obs/{k}" for k in plan.obs]
    next_names = [f"next_obs/{k}" for k in plan.obs] if "next_obs" in members.names and members.next_obs else []
    if "obs" not in members.names:
        raise MalformedDatasetError(path, f"has no obs group: its obs keys differ from the first demo's {sorted(plan.obs)}", demo, "obs")
    try:
        arrays = reads.arrays(demo, [*names, *obs_names, *next_names])
    except MissingFieldError as exc:
        raise MalformedDatasetError(path, f"has no {exc.field}: its obs keys differ from the first demo's {sorted(plan.obs)}",
                                    demo, exc.field) from None
    fields = {f: arrays[f] for f in names}
    ep = EpisodeArrays(demo, int(fields["actions"].shape[0]), {k: arrays["obs/" + k] for k in plan.obs},
                       {k: arrays["next_obs/" + k] for k in plan.obs} if next_names else {}, fields)
    problems = _problems(plan, ep)
    if problems:  # the error's field is the first problem's; the message lists them all
        raise MalformedDatasetError(path, "; ".join(m for _, m in problems), demo, problems[0][0])
    return ep


def _problems(plan: Plan, ep: EpisodeArrays) -> list[tuple[str | None, str]]:
    """``(field, message)`` for every way ``ep`` differs from ``plan`` or would be rejected by import."""
    n, fields, obs, nxt = ep.n, ep.fields, ep.obs, ep.next_obs
    arrays = [*fields.items(), *(("obs/" + k, v) for k, v in obs.items()), *(("next_obs/" + k, v) for k, v in nxt.items())]
    problems: list[tuple[str | None, str]] = [(name, f"{name}: {a.shape[0]} steps, actions has {n}") for name, a in arrays
                                              if a.shape[0] != n]
    problems += [(f"obs/{k}", f"obs/{k}: {v.dtype}{list(v.shape[1:])} differs from the first demo's {plan.obs[k]}")
                 for k, v in obs.items() if not plan.obs[k].matches(v)]
    problems += [(f, f"{f}: dtype {fields[f].dtype} differs from the first demo's {spec.dtype.str}")
                 for f, spec in plan.fields.items() if fields[f].dtype.str != spec.dtype.str]
    width = plan.features["action"]["shape"][0]
    if fields["actions"].ndim != 2 or fields["actions"].shape[1] != width:
        problems.append(("actions", f"actions: shape {fields['actions'].shape}, the first demo's are (T, {width})"))
    problems += [(f, f"{f}: shape {fields[f].shape}, expected ({n},)") for f in ("rewards", "dones") if fields[f].ndim != 1]
    if not ((fields["dones"] == 0) | (fields["dones"] == 1)).all():
        problems.append(("dones", "dones: values must be 0/1 to become LeRobot's next.done"))
    if n == 0:
        problems.append((None, "empty demo (0 steps)"))
    # What import (the HDF5 writer) rejects must not be exported: NaN/Inf in float arrays.
    problems += [(name, f"{name}: contains NaN or Inf") for name, a in arrays if not is_finite(a)]
    return problems


def frame_columns(plan: Plan, ep: EpisodeArrays, index: int, start: int) -> dict[str, np.ndarray]:
    """The numeric LeRobot columns of episode number ``index`` whose first frame is global frame
    ``start`` (features in ``plan.float_dtype``; image columns are the caller's)."""
    n, obs, fdt = ep.n, ep.obs, plan.float_dtype
    cols: dict[str, np.ndarray] = {}
    if plan.state_keys:
        cols["observation.state"] = np.concatenate([obs[k].reshape(n, -1) for k in plan.state_keys], axis=1).astype(fdt)
    if plan.env_state_key is not None:
        cols["observation.environment_state"] = obs[plan.env_state_key].astype(fdt)
    cols["action"] = ep.fields["actions"].astype(fdt)
    cols["next.reward"] = ep.fields["rewards"].astype(fdt)
    cols["next.done"] = ep.fields["dones"].astype(bool)
    cols["timestamp"] = (np.arange(n) / plan.fps).astype(np.float32)
    cols["frame_index"] = np.arange(n, dtype=np.int64)
    cols["episode_index"] = np.full(n, index, dtype=np.int64)
    cols["index"] = np.arange(start, start + n, dtype=np.int64)
    cols["task_index"] = np.zeros(n, dtype=np.int64)
    return cols


def sidecar_steps(plan: Plan, ep: EpisodeArrays, path: str) -> tuple[dict[str, np.ndarray], list[str]]:
    """The sidecar's per-step arrays of ``ep`` (``plan.steps``) and the names it lacks (zeros stand
    in for those, so every row has every column; import drops them again)."""
    out: dict[str, np.ndarray] = {}
    absent: list[str] = []
    for name, spec in plan.steps.items():
        values = ep.obs[name[4:]] if name.startswith("obs/") else ep.fields.get(name)
        if values is None:
            values = np.zeros((ep.n, *spec.shape), dtype=spec.dtype)
            absent.append(name)
        elif not spec.matches(values):
            raise MalformedDatasetError(path, f"{values.dtype}{list(values.shape[1:])} differs from the first demo's {spec}", ep.demo, name)
        out[name] = values
    return out, absent
