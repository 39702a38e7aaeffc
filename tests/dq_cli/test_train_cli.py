"""``dq train`` end to end on a small recorded file (a config file path, a filter key)."""

from __future__ import annotations

import json
import subprocess

from tests.dq_policies.policy_data import make_file


def test_dq_train_on_a_mask(tmp_path, python_exe, subprocess_env):
    data = make_file(tmp_path / "d.hdf5", [24, 30, 36, 40], masks={"better": ["demo_0", "demo_1", "demo_2"]})
    cfg = tmp_path / "tiny.toml"
    cfg.write_text('algo = "bc_mlp"\n[train]\nepochs = 3\nsteps_per_epoch = 2\nbatch_size = 4\n'
                   'validate = false\n[model]\nhidden = [8]\n')
    out = tmp_path / "run"
    cmd = [python_exe, "-m", "dq_cli.main", "train", str(cfg), str(data), "--mask", "better", "--seed", "2",
           "--out", str(out), "--epochs", "2", "--threads", "1"]
    r = subprocess.run(cmd, check=False, env=subprocess_env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr + r.stdout
    lines = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert [x["epoch"] for x in lines if x["event"] == "epoch"] == [1, 2]
    assert lines[0]["dataset"]["train_demos"] == ["demo_0", "demo_1", "demo_2"]
    assert (out / "last.safetensors").is_file()
    bad = subprocess.run([*cmd[:4], "no_such_config", *cmd[5:]], check=False, env=subprocess_env, capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 1 and "no_such_config" in bad.stdout
