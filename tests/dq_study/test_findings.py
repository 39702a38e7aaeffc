"""The curation study's claims checked on a study's cells: direction, noise, missing cells, correlations."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from dq_study.config import StudyConfigError, load_config
from dq_study.findings import findings_table
from dq_study.study import prepare, write_results
from dq_study.testing import FakeRunner

from .conftest import write_study

ROLES = """
[conditions.ph]
dataset = "aug"

[findings]
full_mh = "full"
full_ph = "ph"
better_only = "better_only"
random_100 = "random_10"
filters = ["shortest_10", "kcenter_10"]
augmentation = ["full", "mh_plus_aug", "full_x2"]
"""

VARIANCE = '\n[variance]\ncondition = "random_10"\narchitecture = "bc_rnn"\n'


def _success(rows):
    """rows: (condition, architecture, mean, std, n_seeds)."""
    return pd.DataFrame([{"condition": c, "architecture": a, "success_mean": m, "success_std": s, "n_seeds": n}
                         for c, a, m, s, n in rows])


def _variance(training_std: float, selection_std: float) -> pd.DataFrame:
    return pd.DataFrame([{"source": "training (fixed selection, varied training seed)", "std": training_std, "n": 3},
                         {"source": "selection (fixed training seed, varied selection)", "std": selection_std, "n": 3},
                         {"source": "identical repeats", "std": 0.5, "n": 3}])


NO_VARIANCE = pd.DataFrame(columns=pd.Index(["source", "std", "n"]))
NO_CONDITIONS = pd.DataFrame(columns=pd.Index(["condition", "d_pair"]))


def test_direction_and_noise_per_claim(data):
    cfg = load_config(write_study(data["dir"], extra=ROLES))
    success = _success([
        ("ph", "bc_rnn", 0.70, 0.02, 3), ("full", "bc_rnn", 0.43, 0.06, 3),
        ("full", "diffusion", 0.50, 0.05, 3), ("ph", "diffusion", 0.60, 0.01, 3),
        ("random_10", "diffusion", 0.30, 0.05, 3), ("better_only", "diffusion", 0.28, 0.01, 3),
        ("shortest_10", "bc_rnn", 0.45, 0.01, 3), ("kcenter_10", "bc_rnn", 0.40, 0.01, 3),
        ("shortest_10", "diffusion", 0.45, 0.01, 3),
    ])
    f = findings_table(cfg, success, NO_CONDITIONS, NO_VARIANCE).set_index("finding")
    ph = f.loc["bc_rnn_ph_over_mh"]
    assert (ph["holds"], ph["beyond_noise"]) == (True, True)
    assert ph["diff"] == pytest.approx(0.27) and ph["noise"] == pytest.approx(0.06)
    assert ph["study"] == "0.707 ± 0.019 vs 0.433 ± 0.062" and ph["a_n"] == 3
    assert f.loc["diffusion_mh_over_ph", "holds"] == False  # noqa: E712 - a measured claim that fails here
    rnd = f.loc["diffusion_random_over_better"]
    assert (rnd["holds"], rnd["beyond_noise"]) == (True, False)  # 0.02 apart, seed std 0.05
    best = f.loc["bc_rnn_best_filter_above_mh"]
    assert (best["a"], best["holds"]) == ("shortest_10", True)
    below = f.loc["diffusion_filters_below_mh"]  # kcenter_10 does not run on Diffusion: not awaited
    assert (below["a"], below["holds"], below["note"]) == ("shortest_10", True, "")
    # correlations without coverage statistics: not decided
    assert f.loc["diffusion_dpair_correlates", "holds"] is None


def test_variance_block_widens_the_noise_of_its_architecture(data):
    cfg = load_config(write_study(data["dir"], extra=ROLES + VARIANCE))
    success = _success([("ph", "bc_rnn", 0.50, 0.01, 3), ("full", "bc_rnn", 0.43, 0.01, 3),
                        ("full", "diffusion", 0.50, 0.01, 3), ("ph", "diffusion", 0.43, 0.01, 3)])
    f = findings_table(cfg, success, NO_CONDITIONS, _variance(0.08, 0.05)).set_index("finding")
    assert f.loc["bc_rnn_ph_over_mh", "noise"] == pytest.approx(0.08)  # training std; repeats do not count
    assert f.loc["bc_rnn_ph_over_mh", "beyond_noise"] == False  # noqa: E712
    assert f.loc["diffusion_mh_over_ph", "noise"] == pytest.approx(0.01)  # the block is BC-RNN's only
    assert f.loc["diffusion_mh_over_ph", "beyond_noise"] == True  # noqa: E712


def test_missing_cells_leave_a_claim_undecided(data):
    cfg = load_config(write_study(data["dir"], extra=ROLES))
    success = _success([("full", "bc_rnn", 0.43, 0.06, 3), ("ph", "bc_rnn", math.nan, math.nan, 0),
                        ("shortest_10", "bc_rnn", 0.5, 0.0, 1)])
    f = findings_table(cfg, success, NO_CONDITIONS, NO_VARIANCE).set_index("finding")
    assert f.loc["bc_rnn_ph_over_mh", "holds"] is None and f.loc["bc_rnn_ph_over_mh", "note"] == "cells not run yet"
    partial = f.loc["bc_rnn_best_filter_above_mh"]
    assert partial["holds"] == True  # noqa: E712
    assert partial["note"] == "1 of 2 filters have results; so far: shortest_10 on 1 of 2 seeds"


def test_one_seed_is_no_measure_of_noise_and_partial_filters_wait(data):
    cfg = load_config(write_study(data["dir"], extra=ROLES))
    success = _success([("ph", "bc_rnn", 0.50, 0.0, 1), ("full", "bc_rnn", 0.43, 0.0, 1),
                        ("full", "diffusion", 0.50, 0.05, 3), ("shortest_10", "diffusion", 0.40, 0.0, 1)])
    f = findings_table(cfg, success, NO_CONDITIONS, NO_VARIANCE).set_index("finding")
    one = f.loc["bc_rnn_ph_over_mh"]
    assert one["holds"] == True and one["beyond_noise"] is None and math.isnan(one["noise"])  # noqa: E712
    assert one["note"] == "so far: ph on 1 of 2 seeds, full on 1 of 2 seeds"  # the study plans 2
    # Diffusion runs one filter (kcenter_10 is BC-RNN's only): decided; with both filters on
    # BC-RNN and one of them run below full MH, "the best is above" waits for the other
    assert f.loc["diffusion_filters_below_mh", "holds"] == True  # noqa: E712
    partial = _success([("full", "bc_rnn", 0.43, 0.0, 3), ("shortest_10", "bc_rnn", 0.40, 0.0, 3)])
    row = findings_table(cfg, partial, NO_CONDITIONS, NO_VARIANCE).set_index("finding").loc["bc_rnn_best_filter_above_mh"]
    assert row["holds"] is None and row["note"].startswith("1 of 2 filters have results; undecided")


def test_correlation_over_augmentation_conditions(data):
    cfg = load_config(write_study(data["dir"], extra=ROLES))
    d_pair = {"full": 1.60, "mh_plus_aug": 1.65, "full_x2": 1.55}
    conds = pd.DataFrame([{"condition": c, "d_pair": d} for c, d in d_pair.items()])
    diff = {"full": 0.70, "mh_plus_aug": 0.78, "full_x2": 0.60}
    bc = {"full": 0.40, "mh_plus_aug": 0.30, "full_x2": 0.50}
    success = _success([(c, "diffusion", v, 0.0, 3) for c, v in diff.items()]
                       + [(c, "bc_rnn", v, 0.0, 3) for c, v in bc.items()])
    f = findings_table(cfg, success, conds, NO_VARIANCE).set_index("finding")
    expected = float(np.corrcoef(list(d_pair.values()), list(diff.values()))[0, 1])
    assert f.loc["diffusion_dpair_correlates", "r"] == pytest.approx(expected)
    assert f.loc["diffusion_dpair_correlates", "holds"] == True  # noqa: E712
    assert f.loc["bc_rnn_dpair_no_correlation", "r"] < 0 and f.loc["bc_rnn_dpair_no_correlation", "holds"] == True  # noqa: E712
    # two conditions with results: not enough for a correlation
    fewer = findings_table(cfg, success.loc[success["condition"] != "full_x2"], conds, NO_VARIANCE)
    row = fewer.set_index("finding").loc["diffusion_dpair_correlates"]
    assert row["holds"] is None and row["note"].startswith("2 of 3")


def test_findings_roles_checked_with_lines(data):
    bad = ROLES.replace('full_ph = "ph"', 'full_ph = "phh"') + '\n[conditions.stats_only]\nfrom = "aug"\nrun = false\n'
    bad = bad.replace('random_100 = "random_10"', 'random_100 = "stats_only"')
    with pytest.raises(StudyConfigError) as err:
        load_config(write_study(data["dir"], extra=bad))
    text = str(err.value)
    assert "findings.full_ph: unknown condition 'phh'" in text and "'stats_only' has run = false" in text


def test_study_writes_findings(data):
    runner = FakeRunner()
    study = prepare(write_study(data["dir"], extra=ROLES + VARIANCE), data["dir"] / "out", runner)
    study.grid.run(runner)
    index = write_results(study)
    doc = json.loads((data["dir"] / "out" / "results.json").read_text())
    assert len(doc["findings"]) == 7 and {r["architecture"] for r in doc["findings"]} == {"bc_rnn", "diffusion"}
    assert all(r["holds"] in (True, False) for r in doc["findings"])  # every cell ran: every claim decided
    assert len(pd.read_csv(data["dir"] / "out" / "findings.csv")) == 7
    assert "Findings: does the curation study hold here?" in index.read_text()
