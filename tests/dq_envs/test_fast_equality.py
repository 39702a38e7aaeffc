"""The fast stepping path against robosuite's own step, on the real simulator, bit for bit."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import dq_envs
from dq_envs.fast.equality import compare, random_actions
from dq_envs.operators.profiles import sample_operator
from dq_envs.operators.square_expert import SquareExpert
from dq_envs.robosuite_env import RobosuiteEnv
from dq_errors import InvalidArgument
from dq_envs.fast import kernels

# The fast path needs numba's BLAS to give numpy's bits (checked per machine, see
# kernels.blas_agrees); where they disagree it is off by design and these tests do not apply.
pytestmark = pytest.mark.skipif(
    not all(kernels.blas_agrees(nv, trials=50) for nv in range(9, 41)),
    reason="numba's and numpy's BLAS differ in the last bit on this machine: the fast path is off here",
)


@pytest.mark.parametrize("task", sorted(dq_envs.TASKS))
def test_random_actions_match_robosuite_bit_for_bit(task):
    result = compare(task, seeds=(0, 1), steps=120, source=random_actions)
    assert result.equal, result.first_difference
    assert result.steps == 240 and set(result.worst) >= {"state", "reward", "is_success", "task_stage"}
    assert all(v == 0.0 for v in result.worst.values())


def test_scripted_operator_episode_matches_robosuite():
    # A whole attempt of an okay-tier operator: grasp, carry, place; the expert drives the
    # robosuite-path env and both envs get its actions.
    def operator(seed):
        state = {}

        def act(env, obs, t):
            if t == 0:
                state["expert"] = SquareExpert(env.robosuite_env, sample_operator("okay", seed), np.random.default_rng(seed))
                state["expert"].reset()
            return state["expert"].act()

        return act

    result = compare("Square", seeds=(3,), steps=260, source=operator)
    assert result.equal, result.first_difference
    assert result.worst["task_stage"] == 0.0


def _fast(env) -> bool:
    raw = env.unwrapped
    assert isinstance(raw, RobosuiteEnv)
    return raw.fast


def test_default_is_fast_and_fast_false_forces_robosuite():
    env = gym.make("DQ/Lift-v0")
    assert _fast(env)
    env.close()
    env = gym.make("DQ/Lift-v0", fast=False)
    assert not _fast(env)
    env.close()


def test_unsupported_controller_falls_back_once_and_fast_true_refuses():
    from dq_envs.robosuite_env import robosuite_kwargs

    kwargs = robosuite_kwargs(dq_envs.TASKS["Lift"])
    kwargs["controller_configs"]["body_parts"]["right"]["interpolation"] = "linear"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("DQ/Lift-v0", env_kwargs=kwargs)
        again = gym.make("DQ/Lift-v0", env_kwargs=kwargs)
    said = [w for w in caught if issubclass(w.category, RuntimeWarning) and "no fast path" in str(w.message)]
    assert len(said) == 1 and "interpolation" in str(said[0].message)
    assert not _fast(env) and not _fast(again)
    obs, info = env.reset(seed=0)
    env.step(np.zeros(7))
    env.close()
    again.close()
    with pytest.raises(InvalidArgument, match="interpolation"):
        gym.make("DQ/Lift-v0", env_kwargs=kwargs, fast=True)


def test_new_model_from_xml_rebinds_the_fast_path():
    # reset_to(model_xml=...) builds a new MuJoCo model and data: the fast path follows it.
    from dq_envs.robosuite_env import robosuite_kwargs

    kwargs = dict(robosuite_kwargs(dq_envs.TASKS["Square"]), seed=0)
    slow, fast = RobosuiteEnv(env_kwargs=kwargs, fast=False), RobosuiteEnv(env_kwargs=kwargs)
    slow.reset(seed=5)
    fast.reset(seed=5)
    for a in np.random.default_rng(0).uniform(-1, 1, (10, 7)):
        slow.step(a)
        fast.step(a)
    state, xml = slow.get_state(), slow.get_model_xml()
    obs_s, _ = slow.reset_to(state, model_xml=xml)
    obs_f, _ = fast.reset_to(state, model_xml=xml)
    assert fast.fast and all(np.array_equal(obs_s[k], obs_f[k]) for k in obs_s)
    for a in np.random.default_rng(1).uniform(-1, 1, (30, 7)):
        obs_s, r_s, _, _, info_s = slow.step(a)
        obs_f, r_f, _, _, info_f = fast.step(a)
        assert np.array_equal(info_s["state"], info_f["state"]) and r_s == r_f
        assert all(np.array_equal(obs_s[k], obs_f[k]) for k in obs_s)
    slow.close()
    fast.close()


def test_near_full_arena_steps_through_robosuite(monkeypatch):
    # Above the arena margin the stepper hands each step to robosuite's own step: same states.
    import dq_envs.fast.stepper as stepper

    monkeypatch.setattr(stepper, "ARENA_MARGIN", 0.0)
    result = compare("Lift", seeds=(2,), steps=40, source=random_actions)
    assert result.equal, result.first_difference


def test_blas_disagreement_turns_the_fast_path_off(monkeypatch):
    # The kernels' products must match numpy's bits on the machine itself; if not, robosuite steps.
    import dq_envs.fast.stepper as stepper
    from dq_envs.fast import kernels

    assert kernels.blas_agrees(21, trials=20)
    monkeypatch.setattr(stepper, "_BLAS_AGREES", {})
    monkeypatch.setattr(kernels, "blas_agrees", lambda nv, trials=200: False)
    with pytest.raises(InvalidArgument, match="BLAS"):
        gym.make("DQ/Lift-v0", fast=True)
