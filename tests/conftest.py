"""Shared fixtures. Envs are expensive to build (about a second each): share them per module.

``collected_mh`` is the one collected (real simulator) file of the suite: a small square-mh
(4 demos per operator, 24 in all), collected once per session; tests that need real demos use
it instead of collecting the recipe again. Treat it as read-only (copy before writing masks).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import dq_numerics.auto  # noqa: F401  (the suite computes as the dq command does: pinned kernels)
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def project_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def lerobot_driver():
    """``tools/lerobot_driver.py`` as a module (the project side of the LeRobot 0.4.4 checks)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("lerobot_driver", ROOT / "tools" / "lerobot_driver.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def lerobot_python(lerobot_driver) -> Path:
    """The LeRobot 0.4.4 environment's python (built on first use); skips with DQ_SKIP_LEROBOT=1,
    fails when the environment cannot be built."""
    if os.environ.get("DQ_SKIP_LEROBOT") == "1":
        pytest.skip("DQ_SKIP_LEROBOT=1: LeRobot checks skipped")
    try:
        return lerobot_driver.lerobot_python()
    except lerobot_driver.LeRobotEnvError as exc:
        pytest.fail(f"could not build the LeRobot 0.4.4 environment (set DQ_SKIP_LEROBOT=1 to skip): {exc}")


@pytest.fixture(scope="session")
def python_exe() -> str:
    return sys.executable


@pytest.fixture(scope="session")
def subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@pytest.fixture(scope="session")
def assert_cli_error():
    """A checker of the CLI's one error rule (``dq_cli.errors``) on a CliRunner or subprocess result:
    the exit status, exactly one stderr line ``dq: error: ...`` containing each of ``words``, no traceback."""

    def check(res, code: int, *words: str) -> str:
        rc = res.exit_code if hasattr(res, "exit_code") else res.returncode
        out = res.output if hasattr(res, "output") else res.stdout + res.stderr
        assert rc == code, out
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("dq: error: "), res.stderr
        assert "Traceback" not in out and all(w in lines[0] for w in words), lines[0]
        return lines[0]

    return check


COLLECTED_PER_OPERATOR = 4


@pytest.fixture(scope="session")
def collected_mh(tmp_path_factory: pytest.TempPathFactory):
    """``(path, summary)`` of a small square-mh collected once per session (read-only)."""
    from dq_collect import collect, load_recipe

    out = tmp_path_factory.mktemp("collected") / "small_mh.hdf5"
    summary = collect(load_recipe("square-mh").scaled(COLLECTED_PER_OPERATOR), out, seed=0, workers=2)
    os.chmod(out, 0o444)
    return out, summary


# ---- a small real Square set for the quality and report tests (tests/dq_quality, tests/dq_report):
# scripted operators in the real simulator, recorded through RecordEpisodes -> RobomimicWriter.
# Successes run to the expert's end; failures are real attempts cut by a short horizon (as
# `dq collect --keep-failures` keeps them, with the demo attribute success=False).
# (tier, horizon, reset seed): long horizons end in success, short ones are failed attempts.
PLAN = [("better", 400, 0), ("okay", 400, 1), ("better", 400, 2), ("better", 400, 4),
        ("okay", 70, 6), ("better", 90, 7), ("worse", 110, 8), ("better", 60, 10)]


@pytest.fixture(scope="session")
def recorded_set(tmp_path_factory) -> Path:
    """The pristine recorded file (never written to: copy it with `fresh_copy`)."""
    from benchmarks.attempts import record_attempts

    return record_attempts(tmp_path_factory.mktemp("quality") / "square_small.hdf5", PLAN)


@pytest.fixture
def fresh_copy(recorded_set, tmp_path) -> Path:
    dst = tmp_path / "square_small.hdf5"
    shutil.copy(recorded_set, dst)
    return dst


@pytest.fixture(scope="session")
def unlabelled_set(recorded_set, tmp_path_factory) -> Path:
    """The recorded episodes without any success label (no successes array, no metadata), as a
    real teleoperation log would have them."""
    from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter

    dst = tmp_path_factory.mktemp("unlabelled") / "unlabelled.hdf5"
    with RobomimicReader(recorded_set) as r, RobomimicWriter(dst, r.env_args) as w:
        for d in r.demos():
            ep = r.episode(d)
            ep.successes, ep.task_stages = None, None
            ep.metadata = {k: v for k, v in ep.metadata.items() if k not in ("success", "max_task_stage")}
            w.add_episode(ep)
    return dst


@pytest.fixture(scope="session")
def rendered_square(tmp_path_factory) -> Path:
    """Three short Square demos (14, 9, 11 steps) with real 32x32 agentview frames (read-only)."""
    from tests.rendered import record_rendered

    path = record_rendered(tmp_path_factory.mktemp("rendered") / "square_32.hdf5")
    os.chmod(path, 0o444)
    return path


# ---- a small real camera set (gate 1's frame rules, review clips): two square-ph demos collected
# in the real simulator, then `dq render`'s frames (agentview, 32 px) drawn from their states.
RENDER_SIZE = 32


@pytest.fixture(scope="session")
def rendered_set(tmp_path_factory) -> Path:
    """The rendered file (read-only: copy it before writing masks or injecting defects)."""
    from dq_collect import collect, load_recipe
    from dq_rollouts.render import RenderOptions, render_dataset

    d = tmp_path_factory.mktemp("rendered")
    collect(load_recipe("square-ph").scaled(2), d / "ph.hdf5", seed=0, workers=1)
    out = d / "ph_frames.hdf5"
    render_dataset(d / "ph.hdf5", out, RenderOptions(cameras=("agentview",), size=RENDER_SIZE))
    os.chmod(out, 0o444)
    return out
