"""The examples run as a user would run them."""

from __future__ import annotations

import subprocess


def test_rollout_example(python_exe, project_root, subprocess_env):
    out = subprocess.run(
        [python_exe, str(project_root / "examples" / "rollout.py")],
        capture_output=True, text=True, env=subprocess_env, check=True, timeout=300,
    )
    assert "50 steps" in out.stdout
