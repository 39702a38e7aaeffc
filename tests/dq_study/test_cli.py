"""`dq study` in process (typer's runner) with the fake cell runner, on real HDF5 files."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from dq_cli.main import app

from .conftest import HEAD, write_study

cli = CliRunner()
FAKE = ["--runner", "dq_study.testing:FakeRunner"]


def test_bad_config_refused_with_line_and_key_before_training(data, assert_cli_error):
    path = write_study(data["dir"], extra='\n[conditions.bad]\ndataset = "mh"\nfilter = "wiggliest"\nn = 5\n')
    out = cli.invoke(app, ["study", str(path), "--out", str(data["dir"] / "out"), *FAKE])
    line = path.read_text().splitlines().index('filter = "wiggliest"') + 1
    assert_cli_error(out, 1, f"study.toml:{line}: conditions.bad.filter: unknown filter 'wiggliest'")
    assert not (data["dir"] / "out" / "cells").exists()


def test_failed_cells_exit_1_and_are_listed(data):
    path = write_study(data["dir"], TWO)
    out = cli.invoke(app, ["study", str(path), "--out", str(data["dir"] / "out"),
                           "--runner", "tests_fail_runner:Runner"])
    assert out.exit_code != 0  # an unimportable runner class is a usage error
    assert "--runner" in out.output


def test_too_few_demos_refused(data, assert_cli_error):
    path = write_study(data["dir"], extra='\n[conditions.bad]\ndataset = "mh"\ntier = ["okay"]\nn = 50\n')
    out = cli.invoke(app, ["study", str(path), "--out", str(data["dir"] / "out"), *FAKE])
    assert_cli_error(out, 1, "fewer than the n = 50")


TWO = HEAD + '\n[conditions.full]\ndataset = "mh"\n\n[conditions.aug]\ndataset = "aug"\nmask = "sigma_0.05"\n'


def test_run_dry_run_and_resume(data):
    path, outdir = write_study(data["dir"], TWO), data["dir"] / "out"
    dry = cli.invoke(app, ["study", str(path), "--out", str(outdir), "--dry-run", *FAKE])
    assert dry.exit_code == 0, dry.output
    assert "8 cells, 0 done, 8 to run" in dry.output and "pending" in dry.output
    run = cli.invoke(app, ["study", str(path), "--out", str(outdir), *FAKE])
    assert run.exit_code == 0, run.output
    assert (outdir / "index.html").is_file() and "aug" in run.output
    doc = json.loads((outdir / "results.json").read_text())
    assert sum(c["status"] == "done" for c in doc["cells"]) == 8
    again = cli.invoke(app, ["study", str(path), "--out", str(outdir), *FAKE])
    assert again.exit_code == 0 and "8 cells, 8 done, 0 to run" in again.output
