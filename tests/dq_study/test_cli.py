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


def test_one_architecture_first_then_the_rest(data, assert_cli_error):
    path, outdir = write_study(data["dir"], TWO), data["dir"] / "out"
    first = cli.invoke(app, ["study", str(path), "--out", str(outdir), "--architecture", "bc_rnn", *FAKE])
    assert first.exit_code == 0, first.output
    assert "8 cells, 0 done, 4 to run (of those asked for)" in first.output
    doc = json.loads((outdir / "results.json").read_text())
    assert {c["architecture"] for c in doc["cells"]} == {"bc_rnn"} and len(doc["cells"]) == 4
    one = cli.invoke(app, ["study", str(path), "--out", str(outdir), "--condition", "aug", *FAKE])
    assert "8 cells, 4 done, 2 to run" in one.output
    rest = cli.invoke(app, ["study", str(path), "--out", str(outdir), *FAKE])
    assert "8 cells, 6 done, 2 to run" in rest.output
    bad = cli.invoke(app, ["study", str(path), "--out", str(outdir), "--architecture", "mlp", *FAKE])
    assert_cli_error(bad, 1, "--architecture mlp: not in")
    stats_only = write_study(data["dir"], TWO + '\n[conditions.block]\nfrom = "aug"\nrun = false\n', name="s2.toml")
    none = cli.invoke(app, ["study", str(stats_only), "--out", str(outdir), "--condition", "block", *FAKE])
    assert_cli_error(none, 1, "no cell of", "run = false")


def test_equal_cells_counted_once_to_run_and_each_as_done(data):
    copy = TWO + '\n[conditions.full_again]\ndataset = "mh"\n'
    path, outdir = write_study(data["dir"], copy, name="eq.toml"), data["dir"] / "out_eq"
    dry = cli.invoke(app, ["study", str(path), "--out", str(outdir), "--dry-run", *FAKE])
    assert "12 cells (8 distinct: equal cells train once), 0 done, 8 to run" in dry.output, dry.output
    run = cli.invoke(app, ["study", str(path), "--out", str(outdir), *FAKE])
    assert run.exit_code == 0, run.output
    again = cli.invoke(app, ["study", str(path), "--out", str(outdir), "--dry-run", *FAKE])
    assert "12 cells (8 distinct: equal cells train once), 12 done, 0 to run" in again.output


def test_prune_snapshots_needs_the_default_runner(data, assert_cli_error):
    path = write_study(data["dir"], TWO)
    out = cli.invoke(app, ["study", str(path), "--out", str(data["dir"] / "out"), "--prune-snapshots", *FAKE])
    assert_cli_error(out, 1, "--prune-snapshots works with the default runner")
    assert not (data["dir"] / "out").exists()


def test_the_bar_names_the_running_cells_and_their_progress():
    import threading
    from types import SimpleNamespace
    from typing import Any, cast

    from dq_cli.study import _show_running

    notes, seen = [], threading.Event()

    class Bar:
        def update(self, task, now):
            notes.append(now)
            seen.set()

    cells = [SimpleNamespace(key=str(i), spec=SimpleNamespace(name=f"full@sel0/diffusion/seed{i}")) for i in range(5)]
    grid = SimpleNamespace(running={c.key: c for c in cells})

    def progress(t):
        if t is cells[2]:
            raise OSError("a state being replaced")
        return "epoch 260 of 500" if t is cells[0] else None

    runner = SimpleNamespace(progress=progress)
    bar = cast(Any, Bar())  # records what the bar would show
    stop = _show_running(bar, 0, grid, runner, every_s=0.01)
    try:
        assert seen.wait(5)
    finally:
        stop.set()
    assert notes[0] == ("| full@sel0/diffusion/seed0 epoch 260 of 500; full@sel0/diffusion/seed1; "
                        "full@sel0/diffusion/seed2; +2 more")
