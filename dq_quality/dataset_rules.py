"""Dataset-level rules over the action and proprio columns of a real-robot set: stuck dimensions,
outliers and drift (lerobot-doctor's anomaly checks, defined here so that each finding is exact).

The pass over the episodes keeps, per episode and per array (``actions`` and each proprio key of
the embodiment), a :class:`DimSummary`: per dimension, whether it holds one value over the whole
episode, that value, its least and greatest value, and its mean and sum of squared deviations.
From those:

* ``stuck_dim`` (gate 1, review, per episode): a dimension constant over a whole episode of at
  least ``stuck_dim_min_steps`` steps while another dimension of the same array moves, and that
  moves in at least ``stuck_dim_moving_share`` of the other episodes: that episode is the culprit
  (a sensor or actuator stuck there, not an unused degree of freedom). Measured: the steps it
  stays at its value. A dimension holding one value over every episode while others move is a
  dataset check (``constant``): no episode is the culprit.
* ``outlier`` (gate 1, review, per episode): a value of a dimension more than ``outlier_max_sd``
  standard deviations of the set's frames from the set's mean (lerobot-doctor's "extreme
  outlier", 10 SD): a glitch of a sensor or a command. Measured: the episode's largest such
  distance, in standard deviations.
* ``drift`` (dataset check): with at least ``drift_min_episodes`` episodes, per dimension the
  shift of the mean from the first quarter of the episodes (in the set's order, its recording
  order) to the last, in pooled standard deviations of the frames,
  ``|mean_last - mean_first| / sqrt((var_first + var_last) / 2)``; the largest shift per array,
  flagged above ``drift_max_shift``. (lerobot-doctor divides by the first quarter's standard
  deviation and warns above 3; the pooled form is symmetric in the two quarters.)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dq_datasets.schema import EpisodeRecord
from dq_embodiment.schema import Embodiment
from dq_quality.presets import Thresholds

__all__ = ["DatasetRules", "DimSummary", "dataset_rules", "dim_summaries", "summary_keys"]

ACTIONS = "actions"


@dataclass(frozen=True)
class DimSummary:
    """One array of one episode, per dimension: constant over the episode, its first value, mean,
    sum of squared deviations from the mean, least and greatest value; ``n`` steps; ``names`` per column."""

    n: int
    constant: np.ndarray
    first: np.ndarray
    mean: np.ndarray
    m2: np.ndarray
    names: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray


@dataclass(frozen=True)
class DatasetRules:
    """The rules' results: ``checks`` for the pipeline's dataset checks, ``findings`` per
    culprit episode as ``(rule, key, measured, threshold, detail)``."""

    checks: dict[str, Any]
    findings: dict[str, list[tuple[str, str, float, float, str]]]


def summary_keys(emb: Embodiment) -> tuple[str, ...]:
    """The proprio observation keys of ``emb`` the rules read (besides ``actions``)."""
    return tuple(dict.fromkeys(f.key for f in emb.obs))


def _names(emb: Embodiment, key: str, width: int) -> tuple[str, ...]:
    names = [f"{key}[{i}]" for i in range(width)]
    fields = emb.action if key == ACTIONS else tuple(f for f in emb.obs if f.key == key)
    for f in fields:
        for j, c in enumerate(range(f.start, min(f.stop, width))):
            names[c] = f"{key}[{c}] {f.names[j]}" if f.names else f"{key}[{c}] ({f.name})"
    return tuple(names)


def dim_summaries(ep: EpisodeRecord, emb: Embodiment) -> dict[str, DimSummary]:
    """:class:`DimSummary` of ``actions`` and of each proprio key of ``emb`` the episode has as a
    finite float ``(T, D)`` array."""
    obs = ep.obs or {}
    arrays = {ACTIONS: ep.actions, **{k: obs[k] for k in summary_keys(emb) if k in obs}}
    out = {}
    for key, v in arrays.items():
        a = np.asarray(v)
        if a.ndim != 2 or a.dtype.kind != "f" or not len(a) or not np.isfinite(a).all():
            continue
        a = a.astype(np.float64)
        mean = a.mean(axis=0)
        out[key] = DimSummary(len(a), np.all(a == a[0], axis=0), a[0].copy(), mean, ((a - mean) ** 2).sum(axis=0),
                              _names(emb, key, a.shape[1]), a.min(axis=0), a.max(axis=0))
    return out


def _pooled(parts: Sequence[DimSummary]) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of the frames of ``parts`` together."""
    n = np.array([p.n for p in parts], dtype=np.float64)
    means = np.stack([p.mean for p in parts])
    mean = (n[:, None] * means).sum(axis=0) / n.sum()
    m2 = np.stack([p.m2 for p in parts]).sum(axis=0) + (n[:, None] * (means - mean) ** 2).sum(axis=0)
    return mean, m2 / n.sum()


def _stuck(key: str, demos: list[str], s: list[DimSummary], t: Thresholds,
           findings: dict[str, list[tuple[str, str, float, float, str]]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    const = np.stack([x.constant for x in s])  # (episodes, dims)
    moves_somewhere = np.stack([~x.constant for x in s]).any(axis=1)  # per episode: some dimension moves
    constant, culprits = [], []
    firsts = np.stack([x.first for x in s])
    for d in range(const.shape[1]):
        name = s[0].names[d]
        if const[:, d].all():
            if moves_somewhere.any() and np.all(firsts[:, d] == firsts[0, d]):
                constant.append({"key": key, "dim": d, "name": name, "value": float(firsts[0, d])})
            continue
        moving = int((~const[:, d]).sum())
        others = len(s) - 1
        hit = []
        for e in np.flatnonzero(const[:, d]):
            others_move = bool((~np.delete(s[e].constant, d)).any())
            if s[e].n < t.stuck_dim_min_steps or not others_move or moving < t.stuck_dim_moving_share * others:
                continue
            hit.append(demos[e])
            findings.setdefault(demos[e], []).append((
                "stuck_dim", key, float(s[e].n), float(t.stuck_dim_min_steps),
                f"{name} holds {s[e].first[d]:.6g} over all {s[e].n} steps while other dimensions of {key!r} move; "
                f"it moves in {moving} of the other {others} episodes"))
        if hit:
            culprits.append({"key": key, "dim": d, "name": name, "episodes": hit, "moving_in": moving})
    return constant, culprits


def _outliers(key: str, demos: list[str], s: list[DimSummary], t: Thresholds,
              findings: dict[str, list[tuple[str, str, float, float, str]]]) -> list[dict[str, Any]]:
    mean, var = _pooled(s)
    sd = np.sqrt(var)
    ok = sd > 0
    out = []
    for e, x in enumerate(s):
        far = np.where(ok, np.maximum(np.abs(x.hi - mean), np.abs(x.lo - mean)) / np.where(ok, sd, 1.0), 0.0)
        d = int(np.argmax(far))
        if far[d] > t.outlier_max_sd:
            value = x.hi[d] if abs(x.hi[d] - mean[d]) >= abs(x.lo[d] - mean[d]) else x.lo[d]
            findings.setdefault(demos[e], []).append((
                "outlier", key, float(far[d]), float(t.outlier_max_sd),
                f"{s[0].names[d]} reaches {value:.6g}, {far[d]:.3g} standard deviations of the set's frames from "
                f"their mean {mean[d]:.6g}"))
            out.append({"key": key, "dim": d, "name": s[0].names[d], "episode": demos[e], "sd": float(far[d])})
    return out


def _drift(key: str, s: list[DimSummary], t: Thresholds) -> dict[str, Any] | None:
    q = len(s) // 4
    (m0, v0), (m1, v1) = _pooled(s[:q]), _pooled(s[-q:])
    sd = np.sqrt((v0 + v1) / 2)
    ok = sd > 0
    if not ok.any():
        return None
    shift = np.where(ok, np.abs(m1 - m0) / np.where(ok, sd, 1.0), -np.inf)
    d = int(np.argmax(shift))
    return {"key": key, "dim": d, "name": s[0].names[d], "shift": float(shift[d]), "first_mean": float(m0[d]),
            "last_mean": float(m1[d]), "pooled_std": float(sd[d]), "drift": bool(shift[d] > t.drift_max_shift)}


def dataset_rules(summaries: Mapping[str, Mapping[str, DimSummary]], t: Thresholds) -> DatasetRules:
    """The stuck-dimension, outlier and drift rules over ``summaries`` (demo -> array key -> summary, in
    the set's order)."""
    demos = list(summaries)
    keys = list(dict.fromkeys(k for d in demos for k in summaries[d]))
    findings: dict[str, list[tuple[str, str, float, float, str]]] = {}
    constant: list[dict[str, Any]] = []
    culprits: list[dict[str, Any]] = []
    drift: list[dict[str, Any]] = []
    outliers: list[dict[str, Any]] = []
    for key in keys:
        have = [d for d in demos if key in summaries[d]]
        widths = {summaries[d][key].constant.shape[0] for d in have}
        if len(widths) != 1:
            continue  # not one layout: the schema gate reports the widths
        s = [summaries[d][key] for d in have]
        c, k = _stuck(key, have, s, t, findings)
        constant += c
        culprits += k
        outliers += _outliers(key, have, s, t, findings)
        if len(s) >= max(t.drift_min_episodes, 4):
            got = _drift(key, s, t)
            if got is not None:
                drift.append(got)
    n = len(demos)
    drift_check: dict[str, Any] = {
        "statistic": "|mean(last quarter) - mean(first quarter)| / pooled std, per dimension, largest per array",
        "threshold": t.drift_max_shift, "episodes": n, "quarter": n // 4}
    if n < max(t.drift_min_episodes, 4):
        drift_check["why"] = f"not checked: {n} episodes, the rule needs {max(t.drift_min_episodes, 4)}"
    drift_check |= {"arrays": drift, "drift": any(x["drift"] for x in drift) if "why" not in drift_check else None}
    checks = {"stuck_dims": {"min_steps": t.stuck_dim_min_steps, "moving_share": t.stuck_dim_moving_share,
                             "constant": constant, "culprits": culprits},
              "outliers": {"max_sd": t.outlier_max_sd, "episodes": outliers},
              "drift": drift_check}
    return DatasetRules(checks, findings)
