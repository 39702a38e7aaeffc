"""The project's side of the LeRobot checks (runs in the project's environment, numpy 1.26).

It builds (once) the isolated LeRobot 0.4.4 environment with tools/lerobot_env.sh, turns a
robomimic HDF5 file into the .npz inputs of tools/lerobot_check.py, and runs that script there
by subprocess. Used by tests/dq_datasets/test_lerobot_real.py, tools/lerobot_check.sh and
benchmarks/bench_lerobot_export.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dq_datasets.hdf5 import RobomimicReader  # noqa: E402
from dq_datasets.lerobot.layout import action_names, element_names  # noqa: E402
from dq_datasets.robots import robot_or_none  # noqa: E402
from dq_datasets.lerobot.plan import DEFAULT_STATE_KEYS, ENV_STATE_KEY, TASK_TEXT, image_feature_name  # noqa: E402

ENV_SCRIPT = ROOT / "tools" / "lerobot_env.sh"
CHECK_SCRIPT = ROOT / "tools" / "lerobot_check.py"


class LeRobotEnvError(RuntimeError):
    """The LeRobot environment could not be built (the message holds the build log's tail)."""


def lerobot_python(timeout_s: float = 3600) -> Path:
    """Path of the LeRobot environment's python, building the environment on first use."""
    try:
        proc = subprocess.run(["bash", str(ENV_SCRIPT)], capture_output=True, text=True, timeout=timeout_s)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise LeRobotEnvError(f"{ENV_SCRIPT} failed: {exc}") from exc
    if proc.returncode != 0:
        raise LeRobotEnvError(f"{ENV_SCRIPT} exited {proc.returncode}:\n{proc.stderr[-4000:]}")
    venv = Path(proc.stdout.strip().splitlines()[-1])
    return venv / "bin" / "python"


def _run(python: Path, args: list[str], timeout_s: float) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["HF_HUB_OFFLINE"] = "1"
    with tempfile.TemporaryDirectory(prefix="dq-hf-") as hf_home:  # datasets' Arrow cache: thrown away after
        env["HF_HOME"] = hf_home
        proc = subprocess.run([str(python), str(CHECK_SCRIPT), *args], capture_output=True, text=True, timeout=timeout_s, env=env)
    lines = [ln for ln in proc.stdout.strip().splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"lerobot_check.py {args[0]} exited {proc.returncode} without a result:\n{proc.stderr[-4000:]}")
    result = json.loads(lines[-1])
    result["returncode"] = proc.returncode
    if proc.returncode != 0 and "error" not in result:
        result["error"] = proc.stderr[-4000:]
    return result


def write_expected(
    hdf5: str | Path,
    out_npz: str | Path,
    demos: Sequence[str] | None = None,
    *,
    state_keys: Sequence[str] = DEFAULT_STATE_KEYS,
    env_state_key: str | None = ENV_STATE_KEY,
    task: str | None = None,
    decoded: str | Path | None = None,
) -> list[str]:
    """What LeRobot should read back from an export of ``hdf5``, straight from the HDF5 file
    (``decoded``: an HDF5 file with the same demos whose camera frames are DQ's decoding of the
    export's video, stored as ``decoded__<feature>`` for the check to compare LeRobot's with).

    Returns the feature names written (``observation.state``, ... images).
    """
    cols: dict[str, list[np.ndarray]] = {}
    with RobomimicReader(hdf5) as r:
        demos = list(demos) if demos is not None else r.demos()
        keys = r.obs_keys(demos[0])
        images = [k for k in keys if r.dataset(demos[0], f"obs/{k}").dtype == np.uint8 and r.dataset(demos[0], f"obs/{k}").ndim == 4]
        lengths = []
        for d in demos:
            n = r.num_samples(d)
            lengths.append(n)
            parts = {"observation.state": np.concatenate([r.array(d, f"obs/{k}").reshape(n, -1) for k in state_keys], axis=1)}
            if env_state_key in keys:
                parts["observation.environment_state"] = r.array(d, f"obs/{env_state_key}")
            for k in images:
                parts[image_feature_name(k)] = r.array(d, f"obs/{k}")
            parts["action"] = r.array(d, "actions")
            parts["next.reward"] = r.array(d, "rewards")
            parts["next.done"] = r.array(d, "dones").astype(bool)
            for name, v in parts.items():
                cols.setdefault(name, []).append(v)
        env_args = r.env_args or {}
        fps = int((env_args.get("env_kwargs") or {}).get("control_freq", 20))
        text = task or TASK_TEXT.get(str(env_args.get("env_name")), str(env_args.get("env_name")))
    arrays = {name: np.concatenate(v) for name, v in cols.items()}
    extra: dict[str, np.ndarray] = {}
    if decoded is not None:
        with RobomimicReader(decoded) as r:
            for k in images:
                extra["decoded__" + image_feature_name(k)] = np.concatenate([r.array(d, f"obs/{k}") for d in demos])
    total = int(sum(lengths))
    np.savez(out_npz, lengths=np.array(lengths), fps=np.array(fps), task=np.array(text), index=np.arange(total),
             feature_names=np.array(list(arrays)), **arrays, **extra)
    return list(arrays)


def check_export(python: Path, root: str | Path, expected: str | Path, episodes: Sequence[int] = (), timeout_s: float = 900,
                 *, video_mean_tol: float = 8.0, video_dq_tol: float = 2.0) -> dict[str, Any]:
    """Run ``lerobot_check.py check`` on the export at ``root``; returns its JSON result (video
    features: the tolerances in 0..255 levels, see that script)."""
    args = ["check", "--root", str(root), "--expected", str(expected),
            "--video-mean-tol", str(video_mean_tol), "--video-dq-tol", str(video_dq_tol)]
    if episodes:
        args += ["--episodes", ",".join(str(e) for e in episodes)]
    return _run(python, args, timeout_s)


def write_input(hdf5: str | Path, out_npz: str | Path, demos: Sequence[str] | None = None, *, images: bool = True,
                state_keys: Sequence[str] = DEFAULT_STATE_KEYS, names: bool = False, robot_type: str | None = None,
                env_args: bool = False, success: bool = False) -> int:
    """Arrays of ``hdf5`` for ``lerobot_check.py write``; returns frames.

    ``observation.state`` concatenates ``state_keys``; ``names`` gives state, environment state
    and action the per-column names DQ's export writes; ``robot_type`` is LeRobot's;
    ``env_args`` carries the file's robomimic env_args into ``meta/info.json``; ``success`` writes
    the file's per-step ``successes`` as ``next.success``.
    """
    expected = Path(str(out_npz) + ".exp.npz")
    write_expected(hdf5, expected, demos, state_keys=state_keys)
    exp = dict(np.load(expected))
    out = {"lengths": exp["lengths"], "fps": exp["fps"], "task": exp["task"], "state": exp["observation.state"],
           "action": exp["action"], "reward": exp["next.reward"], "done": exp["next.done"]}
    if "observation.environment_state" in exp:
        out["env"] = exp["observation.environment_state"]
    with RobomimicReader(hdf5) as r:
        picked = list(demos) if demos is not None else r.demos()
        if names:
            width = {k: int(np.prod(r.shape(picked[0], f"obs/{k}")[1:])) for k in state_keys}
            out["state_names"] = np.array([n for k in state_keys for n in element_names(k, width[k])])
            if "env" in out:
                out["env_names"] = np.array(element_names(ENV_STATE_KEY, out["env"].shape[1]))
            out["action_names"] = np.array(action_names(robot_or_none(r), out["action"].shape[1]))
        if env_args:
            out["env_args"] = np.array(json.dumps(r.env_args))
        if success:
            out["success"] = np.concatenate([r.array(d, "successes").astype(bool) for d in picked])
    if robot_type is not None:
        out["robot_type"] = np.array(robot_type)
    if images:
        out.update({"image_" + k[len("observation.images."):]: v for k, v in exp.items() if k.startswith("observation.images.")})
    np.savez(out_npz, **out)
    expected.unlink()
    return int(exp["lengths"].sum())


def lerobot_write(python: Path, root: str | Path, input_npz: str | Path, dtype: str = "float32", timeout_s: float = 1800,
                  *, video: bool = False) -> dict[str, Any]:
    """Write a dataset with LeRobot's own writer (``lerobot_check.py write``; ``video``: camera
    frames as LeRobot's video features); returns timing JSON."""
    args = ["write", "--root", str(root), "--input", str(input_npz), "--dtype", dtype]
    return _run(python, args + (["--video"] if video else []), timeout_s)


def lerobot_episodes(python: Path, root: str | Path, episodes: Sequence[int], timeout_s: float = 600) -> dict[str, Any]:
    """Frames and episode indices ``LeRobotDataset(root=root, episodes=episodes)`` loads."""
    return _run(python, ["episodes", "--root", str(root), "--episodes", ",".join(map(str, episodes))], timeout_s)


def lerobot_convert_v21(python: Path, root: str | Path, timeout_s: float = 900) -> dict[str, Any]:
    """Convert the v2.1 folder ``root`` to v3.0 in place with LeRobot's ``convert_dataset_v21_to_v30``
    (it keeps the original as ``<root>_old`` beside it)."""
    return _run(python, ["convert-v21", "--root", str(root)], timeout_s)
