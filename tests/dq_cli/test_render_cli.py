"""`dq render` from the command line, on a tiny recorded Square file (real simulator and HDF5)."""

from __future__ import annotations

import hashlib
from typing import Any

import gymnasium as gym
import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

import dq_envs  # noqa: F401  (registers DQ/*)
from dq_cli.main import app
from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter
from dq_wrappers import RecordEpisodes

runner = CliRunner()


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    path = tmp_path_factory.mktemp("render_cli") / "src.hdf5"
    env: Any = gym.make("DQ/Square-v0")
    try:
        with RobomimicWriter(path, env.unwrapped.env_metadata()) as writer:
            rec = RecordEpisodes(env, writer)
            for i, n in enumerate((6, 5)):
                rec.reset(seed=i)
                for a in np.random.default_rng(i).uniform(-1, 1, size=(n, 7)):
                    rec.step(a)
                rec.end_episode()
            writer.write_mask("one", ["demo_1"])
    finally:
        env.close()
    return path


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_render_writes_frames_with_a_progress_summary(source, tmp_path):
    before = digest(source)
    out = tmp_path / "img.hdf5"
    res = runner.invoke(app, ["render", str(source), "--cameras", "agentview,robot0_eye_in_hand", "--size", "32",
                              "--out", str(out), "--workers", "2"])
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    assert "2/2" in text and "2 demos with" in text and "(0 were already there)" in text
    assert digest(source) == before
    with RobomimicReader(out) as r:
        assert r.demos() == ["demo_0", "demo_1"] and r.mask("one") == ["demo_1"]
        assert r.shape("demo_0", "obs/agentview_image") == (6, 32, 32, 3)
        assert r.shape("demo_1", "next_obs/robot0_eye_in_hand_image") == (5, 32, 32, 3)
    again = runner.invoke(app, ["render", str(source), "--cameras", "agentview,robot0_eye_in_hand", "--size", "32",
                                "--out", str(out)])
    assert again.exit_code == 0 and "(2 were already there)" in " ".join(again.output.split()), again.output
    part = tmp_path / "one.hdf5"
    res = runner.invoke(app, ["render", str(source), "--cameras", "agentview", "--size", "32", "--out", str(part),
                              "--mask", "one"])
    assert res.exit_code == 0, res.output
    with RobomimicReader(part) as r:
        assert r.demos() == ["demo_1"]


def test_help():
    res = runner.invoke(app, ["render", "--help"])
    assert res.exit_code == 0
    for word in ("--cameras", "--size", "--out", "--mask", "--workers", "--ray"):
        assert word in res.output


def test_bad_input_is_one_typed_line(source, tmp_path, assert_cli_error):
    base = ["render", str(source), "--size", "32"]
    assert_cli_error(runner.invoke(app, [*base, "--cameras", "agentview,nope", "--out", str(tmp_path / "a.hdf5")]),
                     1, "nope", "not in the model")
    assert_cli_error(runner.invoke(app, [*base, "--cameras", "agentview,", "--out", str(tmp_path / "b.hdf5")]),
                     1, "camera names")
    assert_cli_error(runner.invoke(app, [*base, "--cameras", "agentview", "--mask", "missing",
                                         "--out", str(tmp_path / "c.hdf5")]), 1, "missing")
    no_states = tmp_path / "no_states.hdf5"
    no_states.write_bytes(source.read_bytes())
    with h5py.File(no_states, "r+") as f:
        del f["data/demo_1/states"]
    assert_cli_error(runner.invoke(app, ["render", str(no_states), "--cameras", "agentview", "--size", "32",
                                         "--out", str(tmp_path / "d.hdf5")]), 1, "no_states.hdf5", "demo_1", "states")
    assert_cli_error(runner.invoke(app, ["render", str(tmp_path / "absent.hdf5"), "--cameras", "agentview",
                                         "--out", str(tmp_path / "e.hdf5")]), 2, "absent.hdf5")
    assert not any((tmp_path / f"{n}.hdf5").exists() for n in "abcde")
