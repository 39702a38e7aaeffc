"""`dq render` on the real simulator: frames rendered from stored states equal the frames the env
produced while the demo was recorded, robomimic's image layout with everything else copied, the
same file for 1 and 2 workers, an untouched source, resume after an interruption, refusals."""

from __future__ import annotations

import hashlib
import json
import signal
import subprocess
from typing import Any

import gymnasium as gym
import h5py
import numpy as np
import pytest

import dq_envs  # noqa: F401  (registers DQ/*)
from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter
from dq_datasets.hdf5.frames import PARTIAL_GROUP
from dq_datasets.schema import FilterKeyNotFoundError, MissingFieldError, OutputExistsError
from dq_errors import InvalidArgument
from dq_rollouts.render import RenderOptions, render_dataset
from dq_wrappers import RecordEpisodes

CAMERAS = ("agentview", "robot0_eye_in_hand")
KEYS = tuple(f"{c}_image" for c in CAMERAS)
SIZE = 32
STEPS = (14, 9, 11)  # steps per demo of the tiny source
OPTS = RenderOptions(cameras=CAMERAS, size=SIZE)


def h5(path, mode: str = "r") -> Any:
    """An h5py file, untyped (h5py's item types are a union of groups, datasets and types)."""
    return h5py.File(path, mode)


def sha256(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _actions(seed: int, n: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, size=(n, 7))


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A tiny recorded Square file (low-dim obs, states, model) and, per demo, the frames a camera
    env gave while stepping the same reset seed and actions: ``(path, [(T + 1, ...) per key])``."""
    path = tmp_path_factory.mktemp("render") / "src.hdf5"
    low: Any = gym.make("DQ/Square-v0")
    cam = gym.make("DQ/Square-v0", cameras=CAMERAS, camera_size=SIZE)
    seen = []
    try:
        with RobomimicWriter(path, low.unwrapped.env_metadata()) as writer:
            rec = RecordEpisodes(low, writer)
            for i, n in enumerate(STEPS):
                rec.reset(seed=100 + i)
                obs, _ = cam.reset(seed=100 + i)
                frames = {k: [obs[k]] for k in KEYS}
                for a in _actions(i, n):
                    rec.step(a)
                    obs, *_ = cam.step(a)
                    for k in KEYS:
                        frames[k].append(obs[k])
                rec.end_episode()
                seen.append({k: np.stack(v) for k, v in frames.items()})
            writer.write_mask("first_two", ["demo_0", "demo_1"])
            writer.write_mask("last", ["demo_2"])
    finally:
        low.close()
        cam.close()
    return path, seen


@pytest.fixture(scope="module")
def rendered(source, tmp_path_factory):
    path, _ = source
    before = sha256(path)
    out = tmp_path_factory.mktemp("render") / "one.hdf5"
    summary = render_dataset(path, out, OPTS)
    assert sha256(path) == before  # the source is only read
    return out, summary


def test_frames_equal_the_env_frames_while_recording(source, rendered):
    src, seen = source
    out, summary = rendered
    assert summary.demos == 3 and summary.resumed == 0 and summary.frames == sum(STEPS)
    with h5(out) as f:
        for i, n in enumerate(STEPS):
            demo = f[f"data/demo_{i}"]
            for k in KEYS:
                obs, nxt = demo[f"obs/{k}"], demo[f"next_obs/{k}"]
                assert obs.dtype == np.uint8 and obs.shape == (n, SIZE, SIZE, 3)
                assert obs.compression == "gzip" and obs.chunks == (1, SIZE, SIZE, 3)
                assert np.array_equal(obs[()], seen[i][k][:n]), (i, k)  # identical pixels
                assert np.array_equal(nxt[:-1], seen[i][k][1:n])
                # The last next frame: the last action played from the last stored state (as
                # robomimic does), close to the recorded final frame - closer than the one before.
                last, prev = seen[i][k][n].astype(int), seen[i][k][n - 1].astype(int)
                error = np.abs(nxt[-1].astype(int) - last).mean()
                assert error < 0.5 * np.abs(prev - last).mean(), (i, k, error)
                assert obs[()].std() > 0


def test_everything_else_is_copied_bit_for_bit(source, rendered):
    src, _ = source
    out, _ = rendered
    with h5(src) as a, h5(out) as b:
        def check(name: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset):
                other = b[name]
                assert other.dtype == obj.dtype and np.array_equal(other[()], obj[()]), name
            for key in obj.attrs:
                got, want = np.asarray(b[name].attrs[key]), np.asarray(obj.attrs[key])
                assert got.dtype == want.dtype and np.array_equal(got, want), (name, key)

        a["data"].visititems(lambda n, o: check(f"data/{n}", o))
        for key in set(a["data"].attrs) - {"total", "env_args"}:
            assert np.array_equal(np.asarray(a["data"].attrs[key]), np.asarray(b["data"].attrs[key])), key
        a["mask"].visititems(lambda n, o: check(f"mask/{n}", o))
        assert sorted(b["data/demo_0/obs"]) == sorted([*a["data/demo_0/obs"], *KEYS])
        assert b["data"].attrs["total"] == sum(STEPS)
        assert PARTIAL_GROUP not in b
        env_args = json.loads(b["data"].attrs["env_args"])
        src_args = json.loads(a["data"].attrs["env_args"])
        kw = env_args["env_kwargs"]
        assert kw["camera_names"] == list(CAMERAS) and kw["camera_heights"] == kw["camera_widths"] == SIZE
        assert kw["use_camera_obs"] is True and kw["has_offscreen_renderer"] is True and kw["camera_depths"] is False
        assert {k: v for k, v in kw.items() if not k.startswith(("camera_", "use_camera", "has_offscreen"))} == {
            k: v for k, v in src_args["env_kwargs"].items() if not k.startswith(("camera_", "use_camera", "has_offscreen"))}
    with RobomimicReader(out) as r:  # a valid robomimic file for the dataset layer
        assert r.demos() == ["demo_0", "demo_1", "demo_2"] and r.mask("first_two") == ["demo_0", "demo_1"]
        assert r.validate() == []


def test_two_workers_write_the_same_frames_and_a_mask_restricts_the_keys(source, rendered, tmp_path):
    src, _ = source
    out, _ = rendered
    two = tmp_path / "two.hdf5"
    render_dataset(src, two, RenderOptions(cameras=CAMERAS, size=SIZE, workers=2))
    with h5(out) as a, h5(two) as b:
        for i in range(len(STEPS)):
            for g in ("obs", "next_obs"):
                for k in KEYS:
                    assert np.array_equal(a[f"data/demo_{i}/{g}/{k}"][()], b[f"data/demo_{i}/{g}/{k}"][()])
    part = tmp_path / "part.hdf5"
    render_dataset(src, part, RenderOptions(cameras=CAMERAS[:1], size=SIZE, mask="first_two"))
    with RobomimicReader(part) as r:
        assert r.demos() == ["demo_0", "demo_1"]
        assert r.mask("first_two") == ["demo_0", "demo_1"] and r.mask("last") == []
        assert "agentview_image" in r.obs_keys("demo_0") and "robot0_eye_in_hand_image" not in r.obs_keys("demo_0")


_KILLED_AFTER_ONE_DEMO = """
import os, signal, sys
from dq_rollouts.render import RenderOptions, render_dataset

def kill(done, total):
    if done >= 1:
        os.kill(os.getpid(), signal.SIGKILL)  # no cleanup of any kind

render_dataset(sys.argv[1], sys.argv[2], RenderOptions(cameras={cameras!r}, size={size}), progress=kill)
"""


def test_a_killed_render_resumes(source, rendered, tmp_path, python_exe, subprocess_env):
    src, _ = source
    out, _ = rendered
    part = tmp_path / "resume.hdf5"
    code = _KILLED_AFTER_ONE_DEMO.format(cameras=CAMERAS, size=SIZE)
    done = subprocess.run([python_exe, "-c", code, str(src), str(part)], env=subprocess_env, capture_output=True,
                          text=True, timeout=300, check=False)
    assert done.returncode == -signal.SIGKILL, done.stderr
    with h5(part) as f:
        assert list(f["data"]) == ["demo_0"] and "mask" not in f
    with h5(part, "r+") as f, h5(src) as s:  # what a kill while building a demo leaves behind
        s.copy(s["data/demo_1"], f.require_group(PARTIAL_GROUP), name="demo_1")
    summary = render_dataset(src, part, OPTS)
    assert summary.resumed == 1 and summary.demos == 3 and summary.frames == sum(STEPS[1:])
    with h5(out) as a, h5(part) as b:
        for i in range(len(STEPS)):
            for k in KEYS:
                assert np.array_equal(a[f"data/demo_{i}/obs/{k}"][()], b[f"data/demo_{i}/obs/{k}"][()])
        assert b["data"].attrs["total"] == sum(STEPS) and PARTIAL_GROUP not in b
    # Another recipe into the same file is refused, the file untouched.
    before = sha256(part)
    with pytest.raises(OutputExistsError, match="cameras and size"):
        render_dataset(src, part, RenderOptions(cameras=CAMERAS, size=SIZE + 4))
    assert sha256(part) == before


def test_bad_input_is_refused_before_any_work(source, tmp_path):
    src, _ = source
    with pytest.raises(InvalidArgument, match="not in the model"):
        render_dataset(src, tmp_path / "a.hdf5", RenderOptions(cameras=("agentview", "nope"), size=SIZE))
    with pytest.raises(FilterKeyNotFoundError, match="nope"):
        render_dataset(src, tmp_path / "b.hdf5", RenderOptions(cameras=CAMERAS, size=SIZE, mask="nope"))
    no_states = tmp_path / "no_states.hdf5"
    no_states.write_bytes(src.read_bytes())
    with h5(no_states, "r+") as f:
        del f["data/demo_1/states"]
    with pytest.raises(MissingFieldError, match="demo_1.*states"):
        render_dataset(no_states, tmp_path / "c.hdf5", OPTS)
    assert not any((tmp_path / n).exists() for n in ("a.hdf5", "b.hdf5", "c.hdf5"))
