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


def test_small_example(project_root, configs_dir):
    cfg = study_config.load_config(project_root / "examples" / "study_small.toml")
    cells = plan(cfg)
    assert len(cells) == 20  # 5 trained conditions x 2 architectures x 2 seeds (the budget's count)
    assert {c.condition for c in cells} == {"full", "random_100", "better_only", "shortest_100", "mh_plus_aug"}
    assert cfg.architectures["bc_rnn"].config_path == configs_dir / "bc_rnn_cpu.toml"


def test_full_example(project_root, configs_dir):
    cfg = study_config.load_config(project_root / "examples" / "study_full.toml")
    cells = plan(cfg)
    trained = {c.condition for c in cells}
    assert {"mh_duplicate_600", "mh_resample_600", "k_center_100", "mh_plus_multi_010"} <= trained
    assert "multi_010" not in trained  # a building block (run = false)
    bc_only = [c for c in cfg.conditions.values() if c.architectures == ("bc_rnn",)]
    assert len(bc_only) == 9  # table 2's BC-RNN-only filters
    assert cfg.evaluation.episodes == 50 and cfg.seeds == (0, 1, 2)
    extra = [c for c in cells if c.condition == "random_100" and (c.selection_seed or c.repeat or c.seed > 2)]
    assert len(extra) == 4  # variance: 2 more selections, 2 repeats
