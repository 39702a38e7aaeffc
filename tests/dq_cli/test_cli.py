"""The `dq` command line, in process (typer's runner), on real HDF5 files."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from dq_cli.main import app
from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter
from dq_datasets.metrics.synthetic import synthetic_dataset

runner = CliRunner()
ENV_ARGS = {"env_name": "NutAssemblySquare", "env_version": "1.5.2", "type": 1, "env_kwargs": {}}


@pytest.fixture
def mh(tmp_path):
    path = tmp_path / "mh.hdf5"
    with RobomimicWriter(path, ENV_ARGS) as w:
        names = [w.add_episode(ep) for _, ep in synthetic_dataset(4, seed=0, mean_length=60)]
        w.write_mask("better", names[:8])
    return path


def test_help_lists_commands():
    out = runner.invoke(app, ["--help"])
    assert out.exit_code == 0
    for cmd in ("demo", "collect", "info", "metrics", "filter"):
        assert cmd in out.output


def test_info(mh):
    out = runner.invoke(app, ["info", str(mh)])
    assert out.exit_code == 0, out.output
    assert "24 demos" in out.output and "NutAssemblySquare" in out.output and "better" in out.output


def test_metrics_json(mh):
    out = runner.invoke(app, ["metrics", str(mh), "--mask", "better", "--json"])
    assert out.exit_code == 0, out.output
    data = json.loads(out.output)
    assert data["episodes"] == 8 and len(data["per_episode"]) == 8
    cov = data["dataset"]["state_coverage"]
    assert cov["n_samples"] == min(1000, cov["n_states"]) and cov["pairwise_distance"] > 0


def test_filter_writes_mask(mh):
    out = runner.invoke(app, ["filter", str(mh), "--by", "shortest", "--n", "5", "--name", "short5"])
    assert out.exit_code == 0, out.output
    with RobomimicReader(mh) as r:
        names = r.mask("short5")
        lengths = sorted(r.num_samples(d) for d in r.demos())
        assert sorted(r.num_samples(d) for d in names) == lengths[:5]
    again = runner.invoke(app, ["filter", str(mh), "--by", "shortest", "--n", "5", "--name", "short5"])
    assert again.exit_code != 0 and "exists" in str(again.exception)
    bad = runner.invoke(app, ["filter", str(mh), "--by", "tallest", "--n", "5"])
    assert bad.exit_code != 0 and "unknown filter" in str(bad.exception)
