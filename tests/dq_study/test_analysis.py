"""The study's tables and figures from cell records (fake runner) and real small datasets."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from dq_study import analysis
from dq_study.config import load_config
from dq_study.study import analyse, prepare, write_results
from dq_study.testing import FakeRunner

from .conftest import write_study

VARIANCE = """
[variance]
condition = "random_10"
architecture = "bc_rnn"
"""


def _cells(rows):
    cols = ["condition", "architecture", "seed", "selection_seed", "repeat", "success_rate", "status"]
    return pd.DataFrame([dict(zip(cols, r)) for r in rows])


def test_success_table_mean_std_over_training_seeds(data):
    cfg = load_config(write_study(data["dir"], extra=VARIANCE))
    cells = _cells([
        ("random_10", "bc_rnn", 0, 0, 0, 0.200, "done"), ("random_10", "bc_rnn", 1, 0, 0, 0.280, "done"),
        ("full", "bc_rnn", 0, 0, 0, 0.5, "done"), ("full", "bc_rnn", 1, 0, 0, None, "failed"),
        # not main-grid cells: another selection, a repeat, a training seed outside study.seeds
        ("random_10", "bc_rnn", 0, 1, 0, 0.9, "done"), ("random_10", "bc_rnn", 0, 0, 1, 0.9, "done"),
        ("random_10", "bc_rnn", 2, 0, 0, 0.9, "done"),
    ]).assign(mean_stage=1.0)
    t = analysis.success_table(cells, cfg).set_index(["condition", "architecture"])
    r = t.loc[("random_10", "bc_rnn")]
    assert r["n_seeds"] == 2 and r["success_mean"] == pytest.approx(0.24) and r["success_std"] == pytest.approx(0.04)
    f = t.loc[("full", "bc_rnn")]
    assert (f["n_seeds"], f["n_failed"], f["success_mean"]) == (1, 1, 0.5)
    assert math.isnan(f["success_std"]) and analysis.mean_std(f["success_mean"], f["success_std"]) == "0.500"
    assert math.isnan(t.loc[("shortest_10", "diffusion")]["success_mean"])
    assert ("kcenter_10", "diffusion") not in t.index  # that condition runs on bc_rnn only


def test_variance_decomposition_reproduces_table_3_arithmetic(data):
    cfg = load_config(write_study(data["dir"], extra=VARIANCE))
    cells = _cells([
        ("random_10", "bc_rnn", 0, 0, 0, 0.20, "done"), ("random_10", "bc_rnn", 1, 0, 0, 0.28, "done"),
        ("random_10", "bc_rnn", 2, 0, 0, 0.28, "done"), ("random_10", "bc_rnn", 0, 1, 0, 0.28, "done"),
        ("random_10", "bc_rnn", 0, 2, 0, 0.32, "done"), ("random_10", "bc_rnn", 0, 0, 1, 0.20, "done"),
        ("random_10", "bc_rnn", 0, 0, 2, 0.20, "done"), ("random_10", "diffusion", 0, 0, 0, 0.9, "done"),
    ])
    v = analysis.variance_decomposition(cells, cfg)
    assert v["runs"].tolist() == [[0.20, 0.28, 0.28], [0.20, 0.28, 0.32], [0.20, 0.20, 0.20]]
    # the curation study's table 3: 0.253 +- 0.038, 0.267 +- 0.049, 0.200 +- 0.000
    assert np.round(v["mean"], 3).tolist() == [0.253, 0.267, 0.2]
    assert np.round(v["std"], 3).tolist() == [0.038, 0.050, 0.0]  # 0.0499: the seed rounds to 0.049
    assert np.round(v["spread"], 3).tolist() == [0.08, 0.12, 0.0]


def test_correlations_per_architecture_and_group():
    success = pd.DataFrame({
        "condition": list("abcde") * 2, "architecture": ["x"] * 5 + ["y"] * 5,
        "group": ["filter"] * 3 + ["aug"] * 2 + ["filter"] * 3 + ["aug"] * 2,
        "success_mean": [0.1, 0.2, 0.3, 0.4, 0.5, 0.5, 0.4, 0.3, 0.2, 0.1],
    })
    conds = pd.DataFrame({"condition": list("abcde"), "d_pair": [1.0, 2.0, 3.0, 4.0, 5.0],
                          "tier_entropy": [1.0, 1.0, 1.0, 1.0, 1.0], "total_timesteps": [5, 1, 4, 2, 3]})
    c = analysis.correlations(success, conds).set_index(["architecture", "group", "x"])
    assert c.loc[("x", "all", "d_pair"), "r"] == pytest.approx(1.0)
    assert c.loc[("y", "all", "d_pair"), "r"] == pytest.approx(-1.0)
    assert c.loc[("x", "all", "d_pair"), "p"] < 1e-6
    assert c.loc[("x", "filter", "d_pair"), "n"] == 3
    assert c.loc[("x", "aug", "d_pair"), "note"].startswith("2 conditions")
    assert c.loc[("x", "all", "tier_entropy"), "note"] == "constant values"
    from scipy.stats import pearsonr

    r, p = pearsonr([5, 1, 4, 2, 3], [0.1, 0.2, 0.3, 0.4, 0.5])
    assert c.loc[("x", "all", "total_timesteps"), "r"] == pytest.approx(r)
    assert c.loc[("x", "all", "total_timesteps"), "p"] == pytest.approx(p)


def test_condition_stats_composition_and_coverage(data):
    from dq_study.conditions import resolve

    cfg = load_config(write_study(data["dir"]))
    views = resolve(cfg)
    full = analysis.condition_stats(views[("full", 0)], cfg.coverage)
    assert full.tiers == {"better": 10, "okay": 10, "worse": 10} and full.n_demos == full.n_unique == 30
    assert full.tier_entropy == pytest.approx(np.log2(3))
    assert full.total_timesteps == int(views[("full", 0)].table()["length"].sum())
    better = analysis.condition_stats(views[("better_only", 0)], cfg.coverage)
    assert better.tiers == {"better": 10} and better.tier_entropy == 0.0
    aug = analysis.condition_stats(views[("aug", 0)], cfg.coverage)
    assert aug.tiers == {"none": 8}
    assert aug.d_pair is not None and full.d_pair is not None and aug.var is not None and full.var is not None
    assert aug.d_pair < 0.75 * full.d_pair and aug.var < 0.5 * full.var  # generated with half the spread
    dup = analysis.condition_stats(views[("full_x2", 0)], cfg.coverage)
    assert (dup.n_demos, dup.n_unique, dup.total_timesteps) == (60, 30, 2 * full.total_timesteps)
    assert dup.d_pair == pytest.approx(full.d_pair, rel=0.1)


def test_read_curve_accepts_flat_and_nested_logs(tmp_path):
    log = tmp_path / "log.jsonl"
    log.write_text("\n".join([
        json.dumps({"event": "start", "epoch": 0, "seed": 0}),
        json.dumps({"epoch": 0, "train_loss": 2.0, "valid_loss": 3.0}),
        json.dumps({"event": "start", "epoch": 2, "resumed": True}),
        json.dumps({"epoch": 1, "train": {"loss": 1.5}, "valid": {"loss": 2.5}}),
        json.dumps({"epoch": 1, "eval": {"success_rate": 0.4}}),
        "not json", json.dumps({"note": "no epoch"}),
    ]))
    c = analysis.read_curve(log)
    assert c["epoch"].tolist() == [0, 1] and c["train_loss"].tolist() == [2.0, 1.5]
    assert c["valid_loss"].tolist() == [3.0, 2.5] and c.loc[1, "success_rate"] == 0.4


def test_study_outputs(data):
    runner = FakeRunner(fail=("aug",))
    block = '\n[conditions.aug_only_stats]\nfrom = "aug"\nrun = false\n'
    study = prepare(write_study(data["dir"], extra=VARIANCE + block), data["dir"] / "out", runner)
    assert "aug_only_stats" not in {t.spec.condition for t in study.grid.tasks}
    study.grid.run(runner)
    index = write_results(study, wall_s=1.5)
    out = data["dir"] / "out"
    doc = json.loads((out / "results.json").read_text())
    assert doc["n_cells"] == len(study.grid.tasks) and doc["wall_s"] == 1.5
    assert len(doc["cells"]) == len(study.grid.tasks)
    assert {r["reason"] for r in doc["cells"] if r["status"] == "failed"} == {"RuntimeError: simulated policy error in aug"}
    success = pd.read_csv(out / "success.csv")
    assert len(success) == 7 * 2 + 1
    conds = pd.read_csv(out / "conditions.csv").set_index("condition")
    assert conds.loc["mh_plus_aug", "n_demos"] == 38 and conds.loc["mh_plus_aug", "tier_none"] == 8
    assert conds.loc["aug_only_stats", "n_demos"] == 8  # a building block: statistics, no cells
    assert set(pd.read_csv(out / "variance.csv")["n"]) == {3}
    curves = pd.read_csv(out / "curves.csv")
    assert len(curves) == 6 * sum(1 for r in doc["cells"] if r["status"] == "done")
    html = index.read_text()
    assert html.count("data:image/png;base64,") >= 5 and "Variance decomposition" in html
    assert "simulated policy error" in html and "http" not in html.replace("http-equiv", "")
    # analysis of a partly run study: only what has records
    res = analyse(study)
    assert len(res.cells) == len(study.grid.tasks)


def test_cell_costs_split_training_from_selection_rollouts(tmp_path):
    from dq_study.cells import CellResult, CellSpec
    from dq_study.grid import CellRecord

    (tmp_path / "k4").mkdir()  # resumed: the last process trained 5 s, the log's cumulative fit is 50 s
    (tmp_path / "k4" / "log.jsonl").write_text("\n".join(json.dumps(d) for d in [
        {"event": "epoch", "epoch": 1, "wall_s": 40.0}, {"event": "eval", "epoch": 1, "wall_s": 3.0},
        {"event": "start", "epoch": 1, "resumed": True}, {"event": "epoch", "epoch": 2, "wall_s": 50.0}]) + "\n")
    (tmp_path / "k1").mkdir()
    (tmp_path / "k1" / "log.jsonl").write_text("\n".join(json.dumps(d) for d in [
        {"event": "epoch", "epoch": 1, "wall_s": 10.0}, {"event": "eval", "epoch": 1, "wall_s": 4.0},
        {"event": "eval", "epoch": 2, "wall_s": 6.0}]) + "\nnot json\n")

    def record(key, status, log):
        res = CellResult(status=status, success_rate=0.5 if status == "done" else None, train_s=30.0, eval_s=7.0, log=log)
        return CellRecord(key, CellSpec("full", "bc_rnn", 0), res, "sel", 10, 1, 0.0, 1.0, "host")

    costs = analysis.cell_costs([record("k1", "done", "log.jsonl"), record("k2", "done", "gone.jsonl"),
                                 record("k3", "failed", None)], tmp_path)
    assert costs["key"].tolist() == ["k1", "k2"]
    assert len(costs) == 2  # the failed cell is not a cost of the results
    first, missing = costs.iloc[0], costs.iloc[1]
    assert (first["fit_s"], first["selection_rollout_s"], first["final_rollout_s"], first["total_s"]) == (20.0, 10.0, 7.0, 37.0)
    assert (missing["fit_s"], missing["selection_rollout_s"]) == (30.0, 0.0)
    resumed = analysis.cell_costs([CellRecord("k4", CellSpec("full", "bc_rnn", 0),
                                              CellResult(status="done", success_rate=0.5, train_s=5.0, eval_s=7.0,
                                                         log="log.jsonl"), "sel", 10, 1, 0.0, 1.0, "host")], tmp_path)
    row = resumed.iloc[0]
    assert (row["fit_s"], row["selection_rollout_s"], row["train_s"], row["total_s"]) == (50.0, 3.0, 53.0, 60.0)
