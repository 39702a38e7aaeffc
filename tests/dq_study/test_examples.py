"""The shipped study configs parse, and every reference in them resolves (data aside)."""

from __future__ import annotations

import pytest

from dq_study import config as study_config
from dq_study.grid import plan


@pytest.fixture
def configs_dir(tmp_path, monkeypatch):
    for name in ("bc_rnn_cpu", "diffusion_cpu", "bc_rnn_full", "diffusion_full"):
        (tmp_path / f"{name}.toml").write_text("")
    monkeypatch.setattr(study_config, "policies_config_dir", lambda: tmp_path)
    return tmp_path


def test_cpu_example(project_root, configs_dir):
    cfg = study_config.load_config(project_root / "examples" / "study_cpu.toml")
    cells = plan(cfg)
    trained = {c.condition for c in cells}
    assert len(trained) == 13 and {"multi_002", "multi_005", "multi_010"}.isdisjoint(trained)  # building blocks
    assert {"quality_bc", "quality_diffusion", "mh_plus_multi_010", "full_ph"} <= trained
    assert len(cells) == 13 * 2 * 3 + 4  # x 2 architectures x 3 seeds, + the variance block's extras
    assert cfg.evaluation.final_episodes == 50 and cfg.seeds == (0, 1, 2)
    assert cfg.findings is not None and len(cfg.findings["augmentation"]) == 3
    q = cfg.conditions["quality_diffusion"].select
    assert q is not None and (q.family, q.method, q.kwargs()) == ("quality", "diffusion", {"marks": "sim"})


def test_smoke_example_runs_end_to_end(project_root, collected_mh, tmp_path):
    """The shipped smoke config, unchanged, on a small real MH-like set: real training and rollouts."""
    import json
    import shutil

    from typer.testing import CliRunner

    from dq_cli.main import app

    (tmp_path / "examples").mkdir()
    (tmp_path / "datasets").mkdir()
    shutil.copyfile(project_root / "examples" / "study_smoke.toml", tmp_path / "examples" / "study_smoke.toml")
    shutil.copyfile(collected_mh[0], tmp_path / "datasets" / "square_mh.hdf5")
    res = CliRunner().invoke(app, ["study", str(tmp_path / "examples" / "study_smoke.toml"),
                                   "--out", str(tmp_path / "out"), "--threads", "1"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "out" / "results.json").read_text())
    assert [c["status"] for c in doc["cells"]] == ["done"] * 3
    assert all(c["episodes"] == 2 for c in doc["cells"])  # the final evaluation's fresh episodes
    gated = next(c for c in doc["cells"] if c["condition"] == "quality_bc")
    full = next(c for c in doc["cells"] if c["condition"] == "full_mh")
    assert 0 < gated["n_demos"] < full["n_demos"]
    assert {f["finding"] for f in doc["findings"]} >= {"bc_rnn_ph_over_mh"}  # undecided: no PH here


def test_full_example(project_root, configs_dir):
    cfg = study_config.load_config(project_root / "examples" / "study_full.toml")
    cells = plan(cfg)
    trained = {c.condition for c in cells}
    assert {"mh_duplicate_600", "mh_resample_600", "k_center_100", "mh_plus_multi_010"} <= trained
    assert "multi_010" not in trained  # a building block (run = false)
    bc_only = [c for c in cfg.conditions.values() if c.architectures == ("bc_rnn",)]
    assert len(bc_only) == 9  # table 2's BC-RNN-only filters
    assert cfg.evaluation.episodes == 50 and cfg.seeds == (0, 1, 2)
    assert cfg.findings is not None and "full_mh" not in cfg.findings["augmentation"]
    extra = [c for c in cells if c.condition == "random_100" and (c.selection_seed or c.repeat or c.seed > 2)]
    assert len(extra) == 4  # variance: 2 more selections, 2 repeats
