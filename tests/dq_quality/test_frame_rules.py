"""Gate 1's camera-frame rules on real frames: a square-ph set rendered by `dq render`, and copies
of it with black, blank (constant) and frozen frames injected."""

from __future__ import annotations

import shutil
import tomllib
from typing import Any

import h5py
import numpy as np
import pytest

from benchmarks.defects import DEFECTS, FRAME_DEFECTS, FROZEN_FRAMES, inject
from dq_quality import PipelineOptions, run_pipeline
from dq_quality.frame_rules import frame_defects, frame_stats
from dq_quality.presets import ALGORITHMS, PRESET_DIR, load_preset, load_sim_preset

KEY = "agentview_image"
FRAME_RULES = {"black_frames", "blank_frames", "frozen_frames"}
STEP = 40


@pytest.fixture(scope="module")
def thresholds():
    return load_sim_preset("bc")


@pytest.fixture(scope="module")
def clean(rendered_set, thresholds, tmp_path_factory):
    dst = tmp_path_factory.mktemp("clean") / "clean.hdf5"
    shutil.copy(rendered_set, dst)
    return run_pipeline(dst, PipelineOptions(thresholds))


def _frames(path, demo="demo_1") -> tuple[np.ndarray, np.ndarray]:
    f: Any = h5py.File(path, "r")  # untyped: h5py's items are a union of groups, datasets and types
    with f:
        g = f["data"][demo]
        return g[f"obs/{KEY}"][()], g["obs/robot0_joint_pos"][()]


def test_the_clean_rendered_frames_pass_gate_1(clean):
    assert len(clean.verdicts) == 2
    for v in clean.verdicts:
        assert not [f for f in v.findings if f.gate == "schema"], v.findings
        assert v.status == "accepted"


@pytest.mark.parametrize("defect", ["blank_frame", "black_frame", "frozen_frame"])
def test_each_frame_defect_is_caught_by_its_rule_at_its_step(defect, rendered_set, clean, thresholds, tmp_path):
    p = tmp_path / "defect.hdf5"
    shutil.copy(rendered_set, p)
    p.chmod(0o644)
    d = {**DEFECTS, **FRAME_DEFECTS}[defect]
    inject(p, "demo_1", defect, step=STEP)
    result = run_pipeline(p, PipelineOptions(thresholds))
    by = {v.demo: v for v in result.verdicts}
    v = by["demo_1"]
    assert v.status == "rejected" and v.stopped_at == "schema"
    found = [f for f in v.findings if f.rule in FRAME_RULES]
    assert [f.rule for f in found] == [d.rule]  # caught by the right rule only
    f = found[0]
    assert f.key == KEY and f.step == STEP and f.action == "reject"
    assert f.detail.startswith(f"defect.hdf5 demo_1: obs['{KEY}']") and f"step {STEP}" in f.detail
    assert {"key": KEY, "step": STEP}.items() <= f.as_dict().items()
    if defect == "frozen_frame":
        assert f.measured == FROZEN_FRAMES and f.threshold == thresholds.frozen_frame_steps
    assert by["demo_0"].status == {u.demo: u.status for u in clean.verdicts}["demo_0"]


def test_alike_frames_of_a_robot_standing_still_are_not_a_frozen_camera(rendered_set, thresholds):
    frames, joints = _frames(rendered_set)
    frozen = frames.copy()
    frozen[STEP + 1:STEP + 20] = frozen[STEP]
    (f,) = frame_defects(frozen, KEY, thresholds, joints)
    assert f.rule == "frozen_frames" and f.step == STEP and f.measured == 20
    still = joints.copy()  # the robot paused: joints within sensor noise over those steps
    still[STEP:STEP + 20] = joints[STEP] + np.random.default_rng(0).normal(0, 1e-5, (20, joints.shape[1]))
    assert frame_defects(frozen, KEY, thresholds, still) == []
    # without joint positions the motion is unknown: a person looks
    (u,) = frame_defects(frozen, KEY, thresholds, None)
    assert u.rule == "frozen_frames" and u.action == "review" and "unknown" in u.detail
    # a run shorter than the threshold is not frozen
    short = frames.copy()
    short[STEP + 1:STEP + thresholds.frozen_frame_steps - 1] = short[STEP]
    assert frame_defects(short, KEY, thresholds, joints) == []


def test_blockwise_statistics_equal_the_whole_demo_at_once(rendered_set):
    frames, _ = _frames(rendered_set)
    s = frame_stats(frames)
    x = frames.reshape(len(frames), -1).astype(np.float64)
    np.testing.assert_allclose(s.mean, x.mean(axis=1), rtol=1e-5)
    np.testing.assert_allclose(s.std, x.std(axis=1), rtol=1e-4)
    np.testing.assert_allclose(s.diff[1:], np.abs(np.diff(x, axis=0)).mean(axis=1), rtol=1e-5)
    assert np.isnan(s.diff[0]) and len(frames) > 64  # more than one block


def test_every_preset_sets_the_frame_thresholds():
    keys = ("blank_frame_std", "black_frame_mean", "frozen_frame_steps", "frozen_frame_diff", "frozen_frame_motion_rad")
    for name in ALGORITHMS:
        for res, t in ((PRESET_DIR / f"{name}.toml", load_preset(name)),
                       (PRESET_DIR / "calibrated" / f"square_ph_{name}.toml", load_sim_preset(name))):
            table = tomllib.loads(res.read_text())
            assert {k: table[k] for k in keys} == {k: getattr(t, k) for k in keys}
    t = load_preset("bc")
    assert t.black_frame_mean == 10.0 and t.frozen_frame_steps == 5 and t.frozen_frame_diff == 0.05
