"""``dq train`` end to end on a small recorded file (a config file path, a filter key)."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from dq_cli.main import app
from tests.dq_policies.policy_data import make_file


def test_dq_train_on_a_mask(tmp_path, assert_cli_error):
    data = make_file(tmp_path / "d.hdf5", [24, 30, 36, 40], masks={"better": ["demo_0", "demo_1", "demo_2"]})
    cfg = tmp_path / "tiny.toml"
    cfg.write_text('algo = "bc_mlp"\n[train]\nepochs = 3\nsteps_per_epoch = 2\nbatch_size = 4\n'
                   'validate = false\n[model]\nhidden = [8]\n')
    out = tmp_path / "run"
    args = ["train", str(cfg), str(data), "--mask", "better", "--seed", "2", "--out", str(out), "--epochs", "2",
            "--threads", "1"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    lines = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert [x["epoch"] for x in lines if x["event"] == "epoch"] == [1, 2]
    assert lines[0]["dataset"]["train_demos"] == ["demo_0", "demo_1", "demo_2"]
    assert (out / "last.safetensors").is_file() and "2 epochs" in r.output
    again = CliRunner().invoke(app, args)  # resumes: nothing left to do, same checkpoint
    assert again.exit_code == 0 and "2 epochs" in again.output
    assert_cli_error(CliRunner().invoke(app, ["train", "no_such_config", str(data)]), 1, "no_such_config")


def test_dq_train_evaluates_with_the_rollout_engine(tmp_path, assert_cli_error):
    """``--eval-every`` rolls out snapshots in the env rebuilt from the file's env_args (the one
    rollout engine) and keeps the best, which is then reported on fresh episodes (selection.json);
    ``--no-eval`` trains without rollouts."""
    import gymnasium as gym

    import dq_envs  # noqa: F401

    env = gym.make("DQ/Square-v0")
    env_args = env.unwrapped.env_metadata()  # type: ignore[attr-defined]
    env.close()
    data = make_file(tmp_path / "d.hdf5", [24, 30, 36, 40], env_args=env_args)
    cfg = tmp_path / "tiny.toml"
    cfg.write_text('algo = "bc_mlp"\n[train]\nepochs = 2\nsteps_per_epoch = 2\nbatch_size = 4\n'
                   'validate = false\n[model]\nhidden = [8]\n')
    out = tmp_path / "run"
    r = CliRunner().invoke(app, ["train", str(cfg), str(data), "--out", str(out), "--threads", "1",
                                 "--eval-every", "2", "--eval-episodes", "1", "--eval-seed", "5",
                                 "--final-episodes", "2", "--final-seed", "6"])
    assert r.exit_code == 0, r.output
    sel = json.loads((out / "selection.json").read_text())
    assert sel["chosen_epoch"] == 2 and sel["chosen_checkpoint"] == "epoch_0002.safetensors"
    assert (sel["selection"]["seed"], sel["selection"]["episodes"]) == (5, 1)
    assert (sel["final"]["seed"], sel["final"]["episodes"]) == (6, 2) and 0 <= sel["final"]["success_rate"] <= 1
    same = CliRunner().invoke(app, ["train", str(cfg), str(data), "--out", str(out), "--threads", "1",
                                    "--eval-every", "2", "--eval-episodes", "1", "--eval-seed", "5",
                                    "--final-episodes", "2", "--final-seed", "5"])
    assert_cli_error(same, 1, "repeats episodes of the selection seed 5")
    evals = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    evals = [x for x in evals if x["event"] == "eval"]
    assert [x["epoch"] for x in evals] == [2]
    result = evals[0]["result"] if "result" in evals[0] else evals[0]
    assert result["env_id"] == "DQ/Square-v0" and len(result["episodes"]) == 1
    assert 0.0 <= result["success_rate"] <= 1.0 and result["episodes"][0]["steps"] > 0
    assert (out / "best.safetensors").is_file()
    out2 = tmp_path / "run2"
    r2 = CliRunner().invoke(app, ["train", str(cfg), str(data), "--out", str(out2), "--threads", "1",
                                  "--eval-every", "1", "--no-eval"])
    assert r2.exit_code == 0, r2.output
    assert not [x for x in (out2 / "log.jsonl").read_text().splitlines() if '"eval"' in x]
