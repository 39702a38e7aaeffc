"""Presets: the quality-metrics article's table, TOML overrides (refused before any work when wrong), calibration."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from dq_errors import InvalidArgument, NotFound
from dq_quality import ALGORITHMS, calibrate, load_preset, load_thresholds, scan

# the quality-metrics article, "Quality Thresholds by Algorithm": (min success rate, max RMS jerk, min demos, sensitivity)
SEED_TABLE = {"bc": (0.85, 3.0, 500, "high"), "act": (0.80, 4.0, 200, "medium"), "diffusion": (0.70, 5.0, 300, "low"),
              "ibc": (0.80, 4.0, 1000, "medium"), "gail": (0.75, 5.0, 500, "low")}


@pytest.mark.parametrize("name", ALGORITHMS)
def test_presets_carry_the_seed_table(name):
    t = load_preset(name)
    assert (t.min_success_rate, t.max_rms_jerk, t.min_demos, t.noise_sensitivity) == SEED_TABLE[name]
    assert (t.max_speed_cv, t.max_joint_speed_frac) == (0.6, 0.8) and t.algorithm == name


def test_unknown_preset():
    with pytest.raises(NotFound, match="presets"):
        load_preset("ppo")


def test_toml_overrides_and_refusals(tmp_path):
    good = tmp_path / "t.toml"
    good.write_text('extends = "diffusion"\nmax_rms_jerk = 40\nrequired_obs = ["robot0_eef_pos"]\n')
    t = load_thresholds(good)
    assert t.max_rms_jerk == 40.0 and t.min_success_rate == 0.70 and t.required_obs == ("robot0_eef_pos",)
    assert "overrides from t.toml" in t.source
    for text, match in (('extends = "bc"\nmax_jerk = 4\n', "unknown key"),
                        ('extends = "bc"\nmax_rms_jerk = "high"\n', "wrong type"),
                        ('extends = "bc"\nfrozen_steps = 2.5\n', "wrong type"),
                        ('extends = "bc"\nmax_rms_jerk = true\n', "wrong type"),
                        ('max_rms_jerk = 4.0\n', "missing key")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(InvalidArgument, match=match):
            load_thresholds(bad)


def test_bad_thresholds_file_is_refused_before_any_work(recorded_set, tmp_path, python_exe, subprocess_env,
                                                         assert_cli_error):
    data = tmp_path / "d.hdf5"
    shutil.copy(recorded_set, data)
    before = data.stat().st_mtime_ns
    bad = tmp_path / "bad.toml"
    bad.write_text('extends = "bc"\nmax_rms_jerkk = 4\n')
    out = subprocess.run([python_exe, "-m", "dq_cli.main", "quality", "run", str(data), "--thresholds", str(bad)],
                         check=False, capture_output=True, text=True, env=subprocess_env, timeout=120)
    assert_cli_error(out, 1, "unknown key", str(bad))  # a refused argument: exit 1 (dq_cli.errors)
    assert data.stat().st_mtime_ns == before and not data.with_name("d.dq_quality.json").exists()


def test_calibrate_on_a_real_reference_set(recorded_set):
    ref = scan(recorded_set, load_preset("bc")).table
    good = ref.loc[ref["success"] == 1.0]
    for name in ("bc", "diffusion"):
        t = calibrate(load_preset(name), good, name="recorded")
        q = good["rms_jerk"].quantile(0.99)
        assert t.max_rms_jerk == pytest.approx(SEED_TABLE[name][1] * q / 2.0)  # seed: good demos < 2 m/s^3
        assert "calibrated on recorded" in t.source
        assert t.max_joint_speed_frac == 0.8  # rated limit: physical, never calibrated
    # a reference that already meets an article mark keeps it
    smooth = good.assign(eef_speed_cv=0.3)
    assert calibrate(load_preset("bc"), smooth).max_speed_cv == 0.6
