"""A dataset not made yet: its conditions wait, the rest of the study runs and reports."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from dq_cli.main import app
from dq_study.study import prepare, write_results
from dq_study.testing import FakeRunner

from .conftest import HEAD, write_study

cli = CliRunner()
FAKE = ["--runner", "dq_study.testing:FakeRunner"]
CONFIG = HEAD + """
[conditions.full]
dataset = "mh"

[conditions.aug]
dataset = "aug"
mask = "sigma_0.05"
run = false

[conditions.mh_plus_aug]
union = ["full", "aug"]
"""


def test_conditions_on_a_missing_dataset_wait_and_the_rest_is_planned(data):
    data["aug"].unlink()
    path = write_study(data["dir"], CONFIG)
    plan = prepare(path, data["dir"] / "out", FakeRunner(), missing_ok=True)
    assert set(plan.waiting) == {"aug", "mh_plus_aug"} and plan.waiting["aug"].name == "aug.hdf5"
    assert {t.spec.condition for t in plan.grid.tasks} == {"full"}
    plan.grid.run(FakeRunner())
    index = write_results(plan)
    doc = json.loads((data["dir"] / "out" / "results.json").read_text())
    assert doc["waiting"] == ["aug", "mh_plus_aug"] and {c["condition"] for c in doc["conditions"]} == {"full"}
    assert "waiting for their data" in index.read_text() and "aug.hdf5 is not made yet" in index.read_text()


def test_cli_runs_what_has_data_and_refuses_what_waits(data, assert_cli_error):
    data["aug"].unlink()
    path, out = write_study(data["dir"], CONFIG), data["dir"] / "out"
    whole = cli.invoke(app, ["study", str(path), "--out", str(out), *FAKE])
    assert_cli_error(whole, 1, "datasets.aug.path: no such file or folder")
    assert not (out / "cells").exists()
    asked = cli.invoke(app, ["study", str(path), "--out", str(out), "--condition", "mh_plus_aug", *FAKE])
    assert_cli_error(asked, 1, "datasets.aug.path: no such file or folder")
    one = cli.invoke(app, ["study", str(path), "--out", str(out), "--condition", "full", *FAKE])
    assert one.exit_code == 0, one.output
    assert "waiting for their data, not in the grid: aug, mh_plus_aug" in one.output
    assert "4 cells, 0 done, 4 to run (of those asked for)" in one.output
    report = cli.invoke(app, ["study", str(path), "--out", str(out), "--report-only", *FAKE])
    assert report.exit_code == 0 and "4 cells, 4 done" in report.output
