"""Camera observations on the real simulator, rendered offscreen (MUJOCO_GL=egl where unset)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import dq_envs  # noqa: F401  (registers DQ/*)
from dq_envs import rendering
from dq_envs.rendering import RenderingUnavailable
from dq_envs.robosuite_env import RobosuiteEnv
from dq_errors import InvalidArgument

CAMERAS = ("agentview", "robot0_eye_in_hand")
H, W = 32, 40
IMAGE_KEYS = ("agentview_image", "robot0_eye_in_hand_image")
DEPTH_KEYS = ("agentview_depth", "robot0_eye_in_hand_depth")
MOVE = np.array([0.8, 0.0, 0.8, 0.0, 0.0, 0.5, 1.0])


@pytest.fixture(scope="module")
def env():
    e = gym.make("DQ/Square-v0", cameras=CAMERAS, camera_size=(H, W), camera_depth=True)
    yield e
    e.close()


def raw(e) -> RobosuiteEnv:
    assert isinstance(e.unwrapped, RobosuiteEnv)
    return e.unwrapped


def frames(obs):
    return {k: v.copy() for k, v in obs.items() if k.endswith(("_image", "_depth"))}


def assert_same_frames(a, b):
    assert set(a) == set(b)
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_keys_dtypes_shapes(env):
    obs, _ = env.reset(seed=0)
    for k in IMAGE_KEYS:
        assert obs[k].shape == (H, W, 3) and obs[k].dtype == np.uint8
        assert obs[k].std() > 0  # a rendered scene, not a blank buffer
    for k in DEPTH_KEYS:
        assert obs[k].shape == (H, W, 1) and obs[k].dtype == np.float32
        assert 0.0 < obs[k].min() < obs[k].max() < 10.0  # metres
    assert env.unwrapped.image_keys == ("agentview_image", "agentview_depth",
                                        "robot0_eye_in_hand_image", "robot0_eye_in_hand_depth")
    assert "robot0_eef_pos" in obs and obs["robot0_eef_pos"].dtype == np.float64
    assert env.observation_space.contains(obs)
    assert env.observation_space["agentview_image"] == gym.spaces.Box(0, 255, (H, W, 3), np.uint8)


def test_square_size_from_an_int_and_two_envs_in_one_process(env):
    before = frames(env.reset(seed=0)[0])
    e = gym.make("DQ/Lift-v0", cameras="agentview", camera_size=36)
    try:
        obs, _ = e.reset(seed=0)
        assert obs["agentview_image"].shape == (36, 36, 3)
        assert "agentview_depth" not in obs
        # Each env renders in its own GL context, whichever was built last.
        assert_same_frames(before, frames(env.reset(seed=0)[0]))
        assert np.array_equal(obs["agentview_image"], e.reset(seed=0)[0]["agentview_image"])
    finally:
        e.close()
    assert_same_frames(before, frames(env.reset(seed=0)[0]))


def test_closing_or_reloading_another_env_leaves_this_envs_frames_alone(env):
    """A sim is freed (close, a model loaded from XML) in its own GL context, not in whichever env
    rendered last: freeing in another's would delete that env's framebuffers."""
    state = raw(env).get_state()
    before = frames(raw(env).reset_to(state)[0])
    for how in ("close", "reload"):
        other = gym.make("DQ/Square-v0", cameras="agentview", camera_size=24)
        other.reset(seed=1)
        after_build = frames(raw(env).reset_to(state)[0])  # env's context is now the current one
        if how == "close":
            other.close()
        else:
            raw(other).reset_to(raw(other).get_state(), model_xml=raw(other).get_model_xml())
        assert_same_frames(before, after_build)
        assert_same_frames(before, frames(raw(env).reset_to(state)[0]))
        if how == "reload":
            other.close()


def test_images_change_when_the_arm_moves(env):
    obs, _ = env.reset(seed=1)
    before = frames(obs)
    for _ in range(4):
        obs, *_ = env.step(MOVE)
    for k in IMAGE_KEYS:
        assert not np.array_equal(before[k], obs[k]), k
    # The wrist camera moves with the arm: most of its view changes.
    assert (before["robot0_eye_in_hand_image"] != obs["robot0_eye_in_hand_image"]).any(axis=-1).mean() > 0.2


def test_reset_to_reproduces_frames(env):
    env.reset(seed=2)
    obs, *_, info = env.step(MOVE)
    state, recorded = info["state"], frames(obs)
    for _ in range(3):
        env.step(-MOVE)
    again, _ = env.unwrapped.reset_to(state)
    assert_same_frames(recorded, frames(again))


def test_same_seed_same_frames_on_both_stepping_paths(env):
    def run(e):
        obs, _ = e.reset(seed=5)
        out = [frames(obs)]
        for _ in range(2):
            obs, *_ = e.step(MOVE)
            out.append(frames(obs))
        return out

    first = run(env)
    slow = gym.make("DQ/Square-v0", cameras=CAMERAS, camera_size=(H, W), camera_depth=True, fast=False)
    try:
        assert raw(env).fast and not raw(slow).fast
        for a, b in zip(run(env), first):
            assert_same_frames(a, b)
        for a, b in zip(run(slow), first):
            assert_same_frames(a, b)
    finally:
        slow.close()


def test_env_metadata_rebuilds_robosuite_cameras_with_the_same_frames(env):
    import robosuite
    from robosuite.utils.camera_utils import get_real_depth_map

    kwargs = env.unwrapped.env_metadata()["env_kwargs"]
    assert {k: kwargs[k] for k in ("has_renderer", "has_offscreen_renderer", "use_camera_obs", "camera_names",
                                   "camera_heights", "camera_widths", "camera_depths")} == {
        "has_renderer": False, "has_offscreen_renderer": True, "use_camera_obs": True,
        "camera_names": list(CAMERAS), "camera_heights": H, "camera_widths": W, "camera_depths": True}
    env.reset(seed=3)
    obs, *_, info = env.step(MOVE)
    rs = robosuite.make(**kwargs)
    try:
        rs.reset()
        rs.sim.set_state_from_flattened(info["state"])
        rs.sim.forward()
        raw = rs._get_observations(force_update=True)
        for cam in CAMERAS:
            # robosuite's frames are bottom-up (IMAGE_CONVENTION "opengl"); robomimic flips them.
            assert np.array_equal(raw[f"{cam}_image"][::-1], obs[f"{cam}_image"])
            metres = get_real_depth_map(rs.sim, raw[f"{cam}_depth"][::-1]).astype(np.float32)
            assert np.array_equal(metres, obs[f"{cam}_depth"])
            assert not np.array_equal(raw[f"{cam}_image"], obs[f"{cam}_image"])  # the flip is real
    finally:
        rs.close()


def test_low_dim_env_has_no_images_and_no_renderer():
    e = gym.make("DQ/Lift-v0")
    try:
        obs, _ = e.reset(seed=0)
        assert not [k for k in obs if k.endswith(("_image", "_depth"))]
        assert raw(e).image_keys == ()
        assert raw(e).sim._render_context_offscreen is None
        kwargs = raw(e).env_metadata()["env_kwargs"]
        assert kwargs["has_offscreen_renderer"] is False and kwargs["use_camera_obs"] is False
    finally:
        e.close()


def test_env_checkers_pass_with_cameras(env):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")
        gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env, warn=False)


@pytest.mark.parametrize("kwargs", [
    {"cameras": ("agentview", "agentview")},
    {"cameras": ("agentview",), "camera_size": (32,)},
    {"cameras": ("agentview",), "camera_size": 0},
    {"cameras": ("no_such_camera",)},
])
def test_bad_camera_arguments(kwargs):
    with pytest.raises(InvalidArgument):
        gym.make("DQ/Lift-v0", **kwargs)


ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _python(code: str, **env_vars: str | None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    for k, v in env_vars.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, capture_output=True, text=True,
                          timeout=300, cwd=ROOT, check=False)


def test_typed_error_when_no_gl_backend_works():
    done = _python("""
        import gymnasium as gym, dq_envs
        from dq_envs.rendering import RenderingUnavailable
        try:
            gym.make("DQ/Lift-v0", cameras=("agentview",), camera_size=32)
        except RenderingUnavailable as exc:
            print("TYPED", exc)
    """, MUJOCO_GL="no_such_backend")
    out = done.stdout
    assert done.returncode == 0, done.stderr[-2000:]
    assert "TYPED" in out and "MUJOCO_GL=no_such_backend" in out
    assert "libegl1" in out and "libosmesa6" in out


def test_unset_mujoco_gl_is_chosen_in_a_fresh_process_even_after_robosuite_import():
    done = _python("""
        import os, gymnasium as gym, dq_envs
        import robosuite  # sets MUJOCO_GL itself; the env still checks what works
        e = gym.make("DQ/Lift-v0", cameras=("agentview",), camera_size=32)
        obs, _ = e.reset(seed=0)
        import robosuite.utils.binding_utils as b
        print("BACKEND", os.environ["MUJOCO_GL"], b._MUJOCO_GL, obs["agentview_image"].shape)
    """, MUJOCO_GL=None)
    assert done.returncode == 0, done.stderr[-2000:]
    line = [ln for ln in done.stdout.splitlines() if ln.startswith("BACKEND")]
    assert line and line[0].split()[1] in rendering.BACKENDS
    assert line[0].split()[1] == line[0].split()[2] and line[0].endswith("(32, 32, 3)")


def test_selection_falls_back_to_osmesa_when_egl_fails(monkeypatch):
    tried = []

    def probe(backend):
        tried.append(backend)
        return "no EGL here" if backend == "egl" else None

    monkeypatch.setattr(rendering, "_probe", probe)
    monkeypatch.setattr(rendering, "_chosen", None)
    monkeypatch.setattr(rendering, "_USER_MUJOCO_GL", None)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    binding = sys.modules.get("robosuite.utils.binding_utils")
    if binding is not None:
        monkeypatch.setattr(binding, "_MUJOCO_GL", binding._MUJOCO_GL)
    assert rendering.select_gl_backend() == "osmesa"
    assert tried == ["egl", "osmesa"] and os.environ["MUJOCO_GL"] == "osmesa"
    if binding is not None:
        assert binding._MUJOCO_GL == "osmesa"
    assert rendering.select_gl_backend() == "osmesa" and tried == ["egl", "osmesa"]  # checked once

    monkeypatch.setattr(rendering, "_chosen", None)
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.setattr(rendering, "_probe", lambda backend: f"{backend} missing")
    with pytest.raises(RenderingUnavailable, match="MUJOCO_GL=egl: egl missing; MUJOCO_GL=osmesa: osmesa missing"):
        rendering.select_gl_backend()
