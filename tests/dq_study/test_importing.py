"""Importing another run's results.json: equal keys become records, nothing else does."""

from __future__ import annotations

import fcntl
import json
import os
from typing import Any

import pandas as pd
import pytest
from typer.testing import CliRunner

from dq_cli.main import app
from dq_study.grid import LOCK
from dq_study.importing import ResultsFileError, import_results
from dq_study.study import analyse, prepare, write_results
from dq_study.testing import FakeRunner

from .conftest import HEAD, make_dataset, write_study

TWO = HEAD + '\n[conditions.full]\ndataset = "mh"\n\n[conditions.aug]\ndataset = "aug"\nmask = "sigma_0.05"\n'
SPEC = ["condition", "architecture", "seed", "selection_seed", "repeat"]


def _source(data, runner=None, extra: str = "") -> tuple:
    """A study run in its own folder, its results written; returns (config path, results.json)."""
    runner = runner or FakeRunner()
    path = write_study(data["dir"], TWO + extra, name="study.toml")
    plan = prepare(path, data["dir"] / "there", runner)
    plan.grid.run(runner)
    write_results(plan)
    return path, data["dir"] / "there" / "results.json"


def _sorted(df: Any, by: list[str]) -> pd.DataFrame:
    return pd.DataFrame(df).sort_values(by).reset_index(drop=True)


def test_imported_cells_are_not_rerun_and_report_as_the_source(data):
    path, results = _source(data)
    before = results.read_bytes()
    calls = data["dir"] / "calls.txt"
    runner = FakeRunner(calls=calls)
    here = prepare(path, data["dir"] / "here", runner)
    summary = import_results(here.grid, results)
    assert len(summary.imported) == 8 and summary.unmatched == 0 and summary.already_done == []
    assert here.grid.pending() == [] and here.grid.run(runner) == [] and not calls.exists()
    assert results.read_bytes() == before  # the source is only read
    there = json.loads(before)
    ours = analyse(here)
    assert bool(ours.cells["imported"].all())
    pd.testing.assert_frame_equal(_sorted(ours.success, ["condition", "architecture"]),
                                  _sorted(pd.DataFrame(there["success"]), ["condition", "architecture"]),
                                  check_dtype=False)
    cols = ["epoch", "train_loss", "valid_loss"]
    pd.testing.assert_frame_equal(_sorted(ours.curves[SPEC + cols], SPEC + ["epoch"]),
                                  _sorted(pd.DataFrame(there["curves"])[SPEC + cols], SPEC + ["epoch"]),
                                  check_dtype=False)
    cost = ["key", "fit_s", "selection_rollout_s", "final_rollout_s"]
    pd.testing.assert_frame_equal(_sorted(ours.costs[cost], ["key"]), _sorted(pd.DataFrame(there["costs"])[cost], ["key"]),
                                  check_dtype=False)
    # and the results written here import again, unchanged (curves and costs come from the records)
    write_results(here)
    third = prepare(path, data["dir"] / "third", runner)
    assert len(import_results(third.grid, data["dir"] / "here" / "results.json").imported) == 8
    pd.testing.assert_frame_equal(_sorted(analyse(third).curves, SPEC + ["epoch"]), _sorted(ours.curves, SPEC + ["epoch"]))
    again = import_results(here.grid, results)
    assert again.imported == [] and len(again.already_done) == 8


def test_only_equal_keys_and_finished_cells_are_imported(data):
    _, results = _source(data, FakeRunner(fail=("aug",)))  # the aug cells failed there
    # here, "full" trains on other data (a 20-demo cut): its cells are not the source's
    other = write_study(data["dir"], HEAD + '\n[conditions.full]\ndataset = "mh"\nn = 20\nfilter = "random"\n\n'
                        '[conditions.aug]\ndataset = "aug"\nmask = "sigma_0.05"\n', name="other.toml")
    calls = data["dir"] / "calls.txt"
    runner = FakeRunner(calls=calls)
    here = prepare(other, data["dir"] / "here", runner)
    summary = import_results(here.grid, results)
    assert summary.imported == [] and summary.unmatched == 4 and summary.not_done == 4
    here.grid.run(runner)
    assert len(calls.read_text().splitlines()) == 8  # every cell trained here


def test_a_cell_another_process_runs_is_left_to_it(data):
    path, results = _source(data)
    here = prepare(path, data["dir"] / "here", FakeRunner())
    task = here.grid.tasks[0]
    task.workdir.mkdir(parents=True)
    fd = os.open(task.workdir / LOCK, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        summary = import_results(here.grid, results)
    finally:
        os.close(fd)
    assert summary.running_here == [task.spec.name] and len(summary.imported) == 7
    assert here.grid.record(task) is None


@pytest.mark.parametrize("damage, message", [
    (lambda doc: doc["cells"][-1].update(success_rate="high"), "field 'success_rate' is 'high'"),
    (lambda doc: doc["cells"][0].update(success_rate=1.5), "not in [0, 1]"),
    (lambda doc: doc["cells"][0].update(n_demos=3), "field 'n_demos' is 3"),
    (lambda doc: doc.update(cells={}), "no 'cells' list"),
])
def test_a_malformed_results_file_is_refused_naming_file_cell_and_field(data, damage, message):
    path, results = _source(data)
    doc = json.loads(results.read_text())
    damage(doc)
    bad = data["dir"] / "bad.json"
    bad.write_text(json.dumps(doc))
    here = prepare(path, data["dir"] / "here", FakeRunner())
    with pytest.raises(ResultsFileError) as err:
        import_results(here.grid, bad)
    assert str(bad) in str(err.value) and message in str(err.value)
    if isinstance(doc["cells"], list):
        assert any(c["condition"] in str(err.value) for c in doc["cells"])
    assert not list((data["dir"] / "here").glob("cells/*/cell.json"))  # one bad row: nothing written


def test_not_json_is_a_clear_error(data):
    path, _ = _source(data)
    bad = data["dir"] / "results.json"
    bad.write_text('{"cells": [')
    here = prepare(path, data["dir"] / "here", FakeRunner())
    with pytest.raises(ResultsFileError, match="not JSON"):
        import_results(here.grid, bad)


def test_cli_import_dry_run_then_import(data):
    path, results = _source(data)
    outdir = data["dir"] / "here"
    cli = CliRunner()
    fake = ["--runner", "dq_study.testing:FakeRunner"]
    dry = cli.invoke(app, ["study", str(path), "--out", str(outdir), "--import-results", str(results), "--dry-run", *fake])
    assert dry.exit_code == 0, dry.output
    assert "would import 8 cell(s)" in dry.output and "0 done, 8 to run" in dry.output
    assert not list(outdir.glob("cells/*/cell.json"))
    run = cli.invoke(app, ["study", str(path), "--out", str(outdir), "--import-results", str(results), "--report-only", *fake])
    assert run.exit_code == 0, run.output
    assert "imported 8 cell(s)" in run.output and "8 done, 0 to run" in run.output
    shown = cli.invoke(app, ["study", str(path), "--out", str(outdir), "--dry-run", *fake])
    assert shown.output.count("done (imported)") == 8
    doc = json.loads((outdir / "results.json").read_text())
    assert all(c["imported"] for c in doc["cells"])


def test_cells_trained_on_other_demos_are_named_as_such(data):
    path, results = _source(data)
    data["mh"].unlink()
    make_dataset(data["mh"], 30, seed=7)  # the "same" file made again, with other content
    here = prepare(path, data["dir"] / "here", FakeRunner())
    summary = import_results(here.grid, results)
    assert summary.unmatched == 4 and summary.other_data == 4
    assert len(summary.imported) == 4 and all(n.startswith("aug@") for n in summary.imported)  # aug is unchanged
    assert "4 trained on other demos (content digests differ" in summary.line()
    doc = json.loads(results.read_text())
    for row in doc["cells"]:
        del row["selection"]  # a file that does not say what its demos were: no reason is guessed
    old = data["dir"] / "old.json"
    old.write_text(json.dumps(doc))
    again = import_results(prepare(path, data["dir"] / "again", FakeRunner()).grid, old)
    assert again.other_data == 0 and "4 with another training config" in again.line()
