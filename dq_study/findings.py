"""Does the curation study hold here? Its model-dependence findings, checked on a study's cells.

The curation study's central claims (table 1, table 2, section 6 over figure 4) name conditions by role (full
MH, full PH, better-only, random-100, the heuristic filters, the augmentation conditions); a
study config's ``[findings]`` table says which of its conditions play each role. For every claim
the table gives the study's numbers, ours (mean +- population std over training seeds, as
:func:`dq_study.analysis.success_table`), whether the claim's direction holds here, and whether
the difference is larger than the noise beside it: the largest of the two sides' seed stds and,
where the variance block (section 5.3) ran for that architecture, its training and selection
stds (a side with one seed contributes none). A claim with a missing side (cells not run yet, or
a claim over all filters while some have not run and the rest could change it) has ``holds`` None.

Correlation claims use Pearson r (``scipy.stats.pearsonr``) of mean success with D_pair over the
augmentation conditions (figure 4's points; full MH is its dashed baseline, not a point), once
all of them have results and there are at least 3; a positive correlation "holds" at r >= 0.5,
the study's r = 0.76 being the reference, and its absence holds at r < 0.5 (the study's BC-RNN
r = -0.59 is such an absence). With a handful of conditions p is large either way; it is
reported beside r. Each claim is checked on the first architecture of its algorithm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd
from scipy import stats

from dq_study.analysis import mean_std
from dq_study.config import StudyConfig

__all__ = ["CLAIMS", "Claim", "findings_table"]

CORRELATION_MARK = 0.5  # signed r from which a positive correlation counts as present
MIN_POINTS = 3  # conditions a Pearson r needs


@dataclass(frozen=True)
class Claim:
    id: str
    algorithm: str  # the architecture's algorithm (dq_policies): bc_rnn | diffusion
    text: str
    kind: Literal["greater", "best_filter_below", "best_filter_above", "correlates", "no_correlation"]
    a: str = ""  # role of the side claimed larger (or the filters)
    b: str = ""  # role of the other side
    study: tuple[float, float] = (math.nan, math.nan)  # the study's a, b (means) or r, p
    study_std: tuple[float, float] = (math.nan, math.nan)
    source: str = ""


CLAIMS = (
    Claim("bc_rnn_ph_over_mh", "bc_rnn", "BC-RNN: full PH beats full MH", "greater", "full_ph", "full_mh",
          (0.707, 0.433), (0.019, 0.062), "table 1"),
    Claim("diffusion_mh_over_ph", "diffusion", "Diffusion: full MH beats full PH", "greater", "full_mh", "full_ph",
          (0.753, 0.440), (0.025, 0.049), "table 1"),
    Claim("diffusion_random_over_better", "diffusion", "Diffusion: random-100 beats better-only", "greater",
          "random_100", "better_only", (0.607, 0.547), (0.019, 0.034), "table 1"),
    Claim("diffusion_filters_below_mh", "diffusion", "Diffusion: every heuristic filter is below full MH",
          "best_filter_below", "filters", "full_mh", (0.687, 0.753), (0.050, 0.025), "table 2"),
    Claim("bc_rnn_best_filter_above_mh", "bc_rnn", "BC-RNN: the best heuristic filter is just above full MH",
          "best_filter_above", "filters", "full_mh", (0.467, 0.433), (0.041, 0.062), "table 2"),
    Claim("diffusion_dpair_correlates", "diffusion",
          "Diffusion: success correlates with D_pair over the augmentation conditions", "correlates",
          "augmentation", study=(0.76, 0.05), source="section 6, figure 4"),
    Claim("bc_rnn_dpair_no_correlation", "bc_rnn",
          "BC-RNN: success does not correlate with D_pair over the augmentation conditions", "no_correlation",
          "augmentation", study=(-0.59, 0.12), source="section 6, figure 4"),
)

COLUMNS = ["finding", "claim", "source", "architecture", "study", "ours", "diff", "noise", "holds",
           "beyond_noise", "note", "study_a", "study_b", "a", "a_mean", "a_std", "a_n", "b", "b_mean", "b_std",
           "b_n", "r", "p", "n"]


def _side(success: pd.DataFrame, arch: str, condition: str | None) -> tuple[float, float, int]:
    if condition is None:
        return math.nan, math.nan, 0
    row = success.loc[(success["condition"] == condition) & (success["architecture"] == arch)]
    if not len(row) or int(row["n_seeds"].iloc[0]) == 0:
        return math.nan, math.nan, 0
    return float(row["success_mean"].iloc[0]), float(row["success_std"].iloc[0]), int(row["n_seeds"].iloc[0])


def _variance_noise(variance: pd.DataFrame, config: StudyConfig, arch: str) -> list[float]:
    v = config.variance
    if v is None or v.architecture != arch or not len(variance):
        return []
    rows = variance.loc[variance["source"].str.startswith(("training", "selection")) & (variance["n"] >= 2)]
    return [float(s) for s in rows["std"] if math.isfinite(float(s))]


def _best_filter(success: pd.DataFrame, arch: str, filters: tuple[str, ...]) -> str | None:
    scored = [(m, f) for f in filters if not math.isnan(m := _side(success, arch, f)[0])]
    return max(scored)[1] if scored else None


def _undecided(row: dict[str, Any], note: str) -> dict[str, Any]:
    row.update(holds=None, beyond_noise=None, diff=math.nan, noise=math.nan, ours="-", note=note)
    return row


def _compare(claim: Claim, config: StudyConfig, arch: str, success: pd.DataFrame,
             noise_extra: list[float]) -> dict[str, Any]:
    roles = config.findings or {}
    named = tuple(roles.get("filters", ()))
    filters = tuple(f for f in named if config.conditions[f].runs_on(arch))
    a_name = _best_filter(success, arch, filters) if claim.a == "filters" else roles.get(claim.a)
    b_name = roles.get(claim.b)
    a, b = _side(success, arch, a_name), _side(success, arch, b_name)
    row: dict[str, Any] = {"a": a_name, "a_mean": a[0], "a_std": a[1], "a_n": a[2],
                           "b": b_name, "b_mean": b[0], "b_std": b[1], "b_n": b[2], "note": ""}
    played = {claim.a: bool(filters) if claim.a == "filters" else a_name is not None, claim.b: b_name is not None}
    missing = [role for role, ok in played.items() if not ok]
    if missing:
        why = "" if not (claim.a == "filters" and named) else f" (none of the filters runs on {arch})"
        return _undecided(row, f"no condition plays {', '.join(missing)}{why}")
    elsewhere = [n for n in (a_name, b_name) if n is not None and not config.conditions[n].runs_on(arch)]
    if elsewhere:
        return _undecided(row, f"{', '.join(elsewhere)} does not run on {arch}")
    if a[2] == 0 or b[2] == 0:
        return _undecided(row, "cells not run yet")
    diff = a[0] - b[0]
    holds = diff < 0 if claim.kind == "best_filter_below" else diff > 0
    done = [f for f in filters if _side(success, arch, f)[2] > 0] if claim.a == "filters" else []
    if claim.a == "filters" and len(done) < len(filters):
        # the best filter so far can only rise: a filter above full MH already decides "every filter
        # below" (no) and "the best above" (yes); anything else waits for the rest
        row["note"] = f"{len(done)} of {len(filters)} filters have results"
        decided = (claim.kind == "best_filter_below" and not holds) or (claim.kind == "best_filter_above" and holds)
        if not decided:
            return _undecided({**row, "diff": diff}, row["note"] + "; undecided until they all have")
    # a seed std of one seed is no measure of noise
    stds = [sd for sd, n in ((a[1], a[2]), (b[1], b[2])) if n >= 2 and math.isfinite(sd)]
    noise = max([*stds, *(x for x in noise_extra if math.isfinite(x))], default=math.nan)
    row.update(diff=diff, noise=noise, holds=bool(holds),
               beyond_noise=None if math.isnan(noise) else bool(abs(diff) > noise),
               ours=f"{a_name} {mean_std(a[0], a[1])} vs {b_name} {mean_std(b[0], b[1])}")
    seeds = len(config.seeds)
    partial = [f"{name} on {n} of {seeds} seeds" for name, n in ((a_name, a[2]), (b_name, b[2])) if n < seeds]
    if partial:
        row["note"] = "; ".join([*filter(None, [row["note"]]), "so far: " + ", ".join(partial)])
    return row


def _correlation(claim: Claim, roles: dict[str, Any], arch: str, success: pd.DataFrame,
                 conditions: pd.DataFrame) -> dict[str, Any]:
    names = tuple(roles.get("augmentation", ()))
    row: dict[str, Any] = {"n": 0, "a": ", ".join(names), "r": math.nan, "p": math.nan, "holds": None, "ours": "-"}
    if not names:
        return {**row, "note": "no condition plays augmentation"}
    points = []
    for name in names:
        mean = _side(success, arch, name)[0]
        d = np.asarray(pd.to_numeric(conditions.loc[conditions["condition"] == name, "d_pair"], errors="coerce"),
                       dtype=float) if len(conditions) else np.array([])
        d_pair = float(d[0]) if len(d) else math.nan
        if math.isfinite(mean) and math.isfinite(d_pair):
            points.append((d_pair, mean))
    row["n"] = len(points)
    if len(points) < len(names):
        return {**row, "note": f"{len(points)} of {len(names)} augmentation conditions have results"}
    if len(points) < MIN_POINTS:
        return {**row, "note": f"{len(points)} augmentation conditions; a correlation needs {MIN_POINTS}"}
    if len({p[0] for p in points}) < 2 or len({p[1] for p in points}) < 2:
        return {**row, "note": "constant values"}
    res = stats.pearsonr(*np.asarray(points).T)
    r, p = float(res.statistic), float(res.pvalue)  # type: ignore[attr-defined]
    holds = r >= CORRELATION_MARK if claim.kind == "correlates" else r < CORRELATION_MARK
    row.update(r=r, p=p, holds=bool(holds), ours=f"r = {r:.2f}, p = {p:.2f} (n = {len(points)})", note="")
    return row


def findings_table(config: StudyConfig, success: pd.DataFrame, conditions: pd.DataFrame,
                   variance: pd.DataFrame) -> pd.DataFrame:
    """One row per claim of :data:`CLAIMS` whose architecture the study has (see the module doc)."""
    roles = config.findings
    if roles is None:
        return pd.DataFrame(columns=pd.Index(COLUMNS))
    by_algo = {a.algorithm: name for name, a in reversed(list(config.architectures.items()))}
    rows = []
    for claim in CLAIMS:
        arch = by_algo.get(claim.algorithm)
        if arch is None:
            continue
        correlation = claim.kind in ("correlates", "no_correlation")
        study = (f"r = {claim.study[0]:.2f}, p = {claim.study[1]:.2f}" if correlation else
                 f"{mean_std(claim.study[0], claim.study_std[0])} vs {mean_std(claim.study[1], claim.study_std[1])}")
        base = {"finding": claim.id, "claim": claim.text, "source": claim.source, "architecture": arch,
                "study": study, "study_a": claim.study[0], "study_b": claim.study[1], "note": ""}
        extra = (_correlation(claim, roles, arch, success, conditions) if correlation else
                 _compare(claim, config, arch, success, _variance_noise(variance, config, arch)))
        rows.append({**base, **extra})
    return pd.DataFrame(rows).reindex(columns=COLUMNS)
