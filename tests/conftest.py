"""Shared fixtures. Envs are expensive to build (about a second each): share them per module.

``collected_mh`` is the one collected (real simulator) file of the suite: a small square-mh
(4 demos per operator, 24 in all), collected once per session; tests that need real demos use
it instead of collecting the recipe again. Treat it as read-only (copy before writing masks).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def project_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def python_exe() -> str:
    return sys.executable


@pytest.fixture(scope="session")
def subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


COLLECTED_PER_OPERATOR = 4


@pytest.fixture(scope="session")
def collected_mh(tmp_path_factory: pytest.TempPathFactory):
    """``(path, summary)`` of a small square-mh collected once per session (read-only)."""
    from dq_collect import collect, load_recipe

    out = tmp_path_factory.mktemp("collected") / "small_mh.hdf5"
    summary = collect(load_recipe("square-mh").scaled(COLLECTED_PER_OPERATOR), out, seed=0, workers=2)
    os.chmod(out, 0o444)
    return out, summary
