"""Dataset-level metrics in one pass over the episodes (DTW aside: see
:func:`~dq_datasets.metrics.diversity.episode_dtw_matrix`, it is the expensive one).

Episodes a metric cannot use are left out of that metric, with the reason in ``skipped``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np

from dq_datasets.metrics._checks import MetricInputError, finite_array, obs_array
from dq_datasets.metrics.coverage import (
    HullCoverage,
    LengthDistribution,
    StartCoverage,
    StateCoverage,
    coverage_states,
    hull_coverage,
    length_distribution,
    nut_start_xy,
    start_position_coverage,
    state_coverage,
)
from dq_datasets.metrics.diversity import ActionEntropy, GraspSpread, action_entropy, grasp_orientation, grasp_pose_spread
from dq_datasets.robots import EEF_POS
from dq_embodiment.schema import Embodiment
from dq_datasets.schema import EpisodeRecord
from dq_datasets.tasks import TaskDescriptor, UnknownTaskError

__all__ = ["DatasetMetrics", "dataset_metrics"]


@dataclass
class DatasetMetrics:
    """Each field is ``None`` when no episode could give it (the reason is in ``errors``)."""

    n_episodes: int
    state_coverage: StateCoverage | None  # the curation study eq. 2-3
    hull: HullCoverage | None  # the quality-metrics article end-effector convex hull
    starts: StartCoverage | None  # the quality-metrics article object start-position coverage
    lengths: LengthDistribution | None  # the quality-metrics article trajectory-length distribution
    action_entropy: ActionEntropy | None  # the quality-metrics article action entropy
    grasp_spread: GraspSpread | None  # the quality-metrics article grasp-pose diversity
    skipped: dict[str, dict[str, str]] = field(default_factory=dict)  # metric -> {demo: reason}
    errors: dict[str, str] = field(default_factory=dict)  # metric -> why it is None


def _attempt(errors: dict[str, str], name: str, fn: Callable[..., Any], *args: Any) -> Any:
    try:
        return fn(*args)
    except MetricInputError as exc:
        errors[name] = str(exc)
        return None


def _none(errors: dict[str, str], name: str, why: str) -> None:
    errors[name] = why
    return None


def _start(ep: EpisodeRecord, pos_index: int | None) -> tuple[float, float]:
    if pos_index is None:
        raise MetricInputError("obs['object']: the task's object layout is unknown (no task descriptor)")
    return nut_start_xy(obs_array(ep.obs, "object", width=pos_index + 3), pos_index)


# Per-step arrays pooled over episodes (their steps concatenated): every episode must match the first's width.
_POOLED = ("states", "eef", "actions")


def dataset_metrics(
    episodes: Iterable[tuple[str, EpisodeRecord]],
    *,
    n_samples: int = 1000,
    n_trials: int = 5,
    seed: int = 0,
    workspace: np.ndarray | None = None,
    start_bins: tuple[int, int] = (5, 10),
    entropy_bins: int = 5,
    task: TaskDescriptor | None = None,
    robot: Embodiment | None = None,
) -> DatasetMetrics:
    """All dataset-level metrics except DTW, reading each episode once.

    States for eq. 2-3 are pooled over every step of every usable episode, then sampled
    (``n_samples`` per trial, ``n_trials`` trials, ``seed``) as in the curation study's section 3.4.
    ``task`` (the file's :class:`~dq_datasets.tasks.TaskDescriptor`, e.g. ``view.task()``)
    gives the object layout and width, placement range and workspace box, ``robot`` (its
    :class:`~dq_embodiment.schema.Embodiment`) the action width; ``workspace`` overrides the
    task's box. Without them the metrics that need them are ``None`` with the reason in
    ``errors`` (state coverage then pools the object columns as stored, actions of any width).
    """
    no_task = "the task is unknown (no task descriptor)"
    pos_index = None if task is None else task.object_slice("object_pos").start
    object_dim = None if task is None else task.object_dim
    action_dim = None if robot is None else robot.action_dim
    placement: dict[str, Any] = {}
    box_error = start_error = None
    if workspace is None:
        try:
            if task is None:
                raise UnknownTaskError(f"{no_task}: no workspace box; pass workspace=")
            workspace = np.asarray(task.workspace_box(), dtype=float)
        except UnknownTaskError as exc:
            box_error = str(exc)
    try:
        if task is None:
            raise UnknownTaskError(f"{no_task}: no object layout or placement range")
        placement = dict(zip(("x_range", "y_range"), task.placement()))
    except UnknownTaskError as exc:
        start_error = str(exc)
    parts: dict[str, list] = {k: [] for k in ("states", "eef", "starts", "lengths", "actions", "grasps")}
    skipped: dict[str, dict[str, str]] = {k: {} for k in parts}
    getters = {
        "states": lambda ep: coverage_states(ep, object_dim),
        "eef": lambda ep: obs_array(ep.obs, EEF_POS, width=3, cols=slice(0, 3)),
        "starts": lambda ep: _start(ep, pos_index),
        "lengths": lambda ep: finite_array(ep.actions, "actions", width=action_dim).shape[0],
        "actions": lambda ep: finite_array(ep.actions, "actions", width=action_dim),
        "grasps": lambda ep: grasp_orientation(ep)[1],
    }
    n = 0
    skip = {"starts"} if start_error is not None else set()
    for name, ep in episodes:
        n += 1
        for key, get in getters.items():
            if key in skip:
                continue
            try:
                got = get(ep)
                if key in _POOLED and parts[key] and got.shape[1:] != parts[key][0].shape[1:]:
                    raise MetricInputError(f"{key}: {got.shape[1:]} per step, the first usable episode has "
                                           f"{parts[key][0].shape[1:]}; they cannot be pooled")
                parts[key].append(got)
            except MetricInputError as exc:
                skipped[key][str(name)] = str(exc)
    errors: dict[str, str] = {}

    def stacked(key: str) -> np.ndarray | None:
        if not parts[key]:
            errors[key] = "no usable episode"
            return None
        return np.concatenate(parts[key]) if key in _POOLED else np.asarray(parts[key])

    def run(key: str, name: str, fn: Callable[..., Any], *args: Any) -> Any:
        data = stacked(key)
        return None if data is None else _attempt(errors, name, fn, data, *args)

    return DatasetMetrics(
        n_episodes=n,
        state_coverage=run("states", "state_coverage", state_coverage, n_samples, n_trials, seed),
        hull=run("eef", "hull", hull_coverage, workspace) if box_error is None else _none(errors, "hull", box_error),
        starts=(run("starts", "starts", lambda xy: start_position_coverage(xy, bins=start_bins, **placement))
                if start_error is None else _none(errors, "starts", start_error)),
        lengths=run("lengths", "lengths", length_distribution),
        action_entropy=run("actions", "action_entropy", lambda a: action_entropy(a, entropy_bins, embodiment=robot)),
        grasp_spread=run("grasps", "grasp_spread", grasp_pose_spread),
        skipped={k: v for k, v in skipped.items() if v},
        errors=errors,
    )
