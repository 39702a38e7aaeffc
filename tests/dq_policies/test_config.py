"""Config files: packaged configs parse; unknown keys and wrong types are refused by name."""

from __future__ import annotations

import pytest

from dq_policies.config import (
    BCRNNModel,
    ConfigError,
    DiffusionModel,
    config_names,
    load_config,
)


def test_packaged_configs():
    assert {"bc_rnn_full", "bc_rnn_cpu", "diffusion_full", "diffusion_cpu", "bc_mlp_cpu"} <= set(config_names())
    full = load_config("bc_rnn_full")
    assert full.model == BCRNNModel() and full.train.epochs == 2000 and full.train.steps_per_epoch == 100
    assert full.train.eval_every == 50 and full.train.eval_episodes == 50 and full.train.lr == 1e-4
    d = load_config("diffusion_full")
    assert isinstance(d.model, DiffusionModel) and d.model.down_dims == (256, 512, 1024)
    assert (d.train.lr_schedule, d.train.warmup_steps, d.train.weight_decay) == ("cosine", 500, 1e-6)
    small = load_config("diffusion_cpu").model
    assert isinstance(small, DiffusionModel) and small.inference == "ddim"
    for name in config_names():
        assert load_config(name).name == name


@pytest.mark.parametrize("text, key", [
    ('algo = "bc_rnn"\n[model]\nrnn_hiden = 3\n', "rnn_hiden"),
    ('algo = "bc_rnn"\n[train]\nepochs = "ten"\n', "[train].epochs"),
    ('algo = "bc_rnn"\n[train]\nlr = true\n', "[train].lr"),
    ('algo = "bc_rnn"\nobs_keys = "object"\n', "obs_keys"),
    ('algo = "transformer"\n', "algo"),
    ('algo = "diffusion"\n[model]\nprediction_horizon = 6\naction_horizon = 8\n', "action_horizon"),
    ('algo = "diffusion"\n[model]\ninference = "fast"\n', "[model].inference"),
    ('algo = "bc_mlp"\nextra = 1\n', "extra"),
    ('algo = "bc_mlp"\n[train]\nbatch_size = 0\n', "batch_size"),
])
def test_bad_configs_name_the_key(tmp_path, text, key):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_config(p)
    assert key in str(e.value) and str(p) in str(e.value)


def test_unknown_name():
    with pytest.raises(ConfigError, match="bc_rnn_cpu"):
        load_config("no_such_config")


def test_a_run_of_one_config_is_a_run_of_another_only_when_training_matches():
    import dataclasses

    cfg = load_config("diffusion_cpu")
    more_episodes = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, eval_episodes=3))
    other_lr = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, lr=cfg.train.lr * 2))
    assert more_episodes.trains_as(cfg) and cfg.trains_as(more_episodes)
    assert not other_lr.trains_as(cfg) and not cfg.with_epochs(cfg.train.epochs + 1).trains_as(cfg)
