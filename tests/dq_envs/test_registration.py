"""Registration: ids exist after `import dq_envs`, robosuite is not imported by it."""

from __future__ import annotations

import subprocess

import gymnasium as gym

import dq_envs


def test_ids_registered():
    for env_id in ("DQ/Square-v0", "DQ/Lift-v0", "DQ/Can-v0"):
        spec = gym.spec(env_id)
        assert spec.entry_point == "dq_envs.robosuite_env:RobosuiteEnv"
        assert spec.max_episode_steps == 400
    assert dq_envs.ENV_IDS == ("DQ/Square-v0", "DQ/Lift-v0", "DQ/Can-v0")


def test_import_does_not_import_robosuite(python_exe, subprocess_env):
    code = (
        "import sys, gymnasium as gym, dq_envs; gym.register_envs(dq_envs); "
        "gym.spec('DQ/Square-v0'); "
        "print('robosuite' in sys.modules, 'mujoco' in sys.modules)"
    )
    out = subprocess.run(
        [python_exe, "-c", code], capture_output=True, text=True, env=subprocess_env, check=True
    )
    assert out.stdout.strip().splitlines()[-1] == "False False"


def test_reimport_is_idempotent():
    import importlib

    importlib.reload(dq_envs)
    assert "DQ/Square-v0" in gym.registry
