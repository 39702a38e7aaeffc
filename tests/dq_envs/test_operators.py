"""Tests for the scripted Square expert and the operator model (real simulator, ~30 s)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from dq_envs.operators import (
    EXPERT,
    TIERS,
    OperatorProfile,
    Phase,
    SquareExpert,
    Tier,
    sample_operator,
)


# ---------------------------------------------------------------------------- profiles (no sim)
def test_sample_operator_is_deterministic_per_seed() -> None:
    for tier in TIERS:
        assert sample_operator(tier, 5) == sample_operator(tier, 5)  # type: ignore[arg-type]
        assert sample_operator(tier, 5) != sample_operator(tier, 6)  # type: ignore[arg-type]


def test_tiers_differ_from_each_other_for_the_same_seed() -> None:
    tiers: tuple[Tier, ...] = ("better", "okay", "worse")
    profiles = {tier: sample_operator(tier, 3) for tier in tiers}
    assert len({dataclasses.astuple(p) for p in profiles.values()}) == 3
    assert {p.tier for p in profiles.values()} == {"better", "okay", "worse"}


@pytest.mark.parametrize(
    ("field", "direction"),
    [("speed_cap", -1), ("pos_gain", -1), ("noise_prop", +1), ("lag_steps", +1),
     ("hesitate_prob", +1), ("aim_std", +1), ("tolerance", +1), ("premature_close_prob", +1)],
)
def test_profiles_are_ordered_by_tier(field: str, direction: int) -> None:
    tiers: tuple[Tier, ...] = ("better", "okay", "worse")
    means = [np.mean([getattr(sample_operator(tier, s), field) for s in range(12)])
             for tier in tiers]
    assert all(direction * (b - a) > 0 for a, b in zip(means, means[1:])), (field, means)


def test_invalid_tier_and_seed_raise_value_error() -> None:
    with pytest.raises(ValueError, match="unknown operator tier"):
        sample_operator("expert", 0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="operator_seed"):
        sample_operator("okay", -1)


def test_profile_validates_its_fields() -> None:
    with pytest.raises(ValueError, match="inertia"):
        OperatorProfile(inertia=1.0)
    with pytest.raises(ValueError, match="carry_height"):
        OperatorProfile(carry_height=0.9)
    with pytest.raises(ValueError, match="hesitate_prob"):
        OperatorProfile(hesitate_prob=2.0)
    assert EXPERT.to_dict()["name"] == "expert"


# ---------------------------------------------------------------------------- simulator
@pytest.fixture(scope="module")
def env() -> Iterator[Any]:
    suite = pytest.importorskip("robosuite")
    from robosuite.controllers import load_composite_controller_config

    cfg = load_composite_controller_config(controller="BASIC", robot="Panda")
    env = suite.make("NutAssemblySquare", robots="Panda", controller_configs=cfg,
                     has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False,
                     use_object_obs=True, control_freq=20, ignore_done=True,
                     reward_shaping=False, hard_reset=False)
    yield env
    env.close()


def _episode(env: Any, expert: SquareExpert, seed: int, cap: int) -> tuple[bool, int, np.ndarray]:
    env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
    env.reset()
    expert.reset()
    actions = []
    for step in range(cap):
        action = expert.act()
        assert action.shape == (7,) and np.all(np.abs(action) <= 1.0)
        actions.append(action)
        env.step(action)
        if expert.done and env._check_success():
            return True, step + 1, np.asarray(actions)
    return False, cap, np.asarray(actions)


def test_expert_succeeds_within_400_steps(env: Any) -> None:
    expert = SquareExpert(env, EXPERT, np.random.default_rng(0))
    results = [_episode(env, expert, seed, 400) for seed in range(5)]
    assert sum(ok for ok, _, _ in results) >= 4, [(ok, n) for ok, n, _ in results]
    assert expert.phase is Phase.DONE and expert.phase_name == "done"
    # The gripper closes once and opens once in a clean demo.
    actions = results[-1][2]
    assert np.count_nonzero(np.diff(np.sign(actions[:, 6]))) == 2


def test_expert_is_deterministic_for_a_seeded_generator(env: Any) -> None:
    profile = sample_operator("okay", 1)
    runs = []
    for _ in range(2):
        expert = SquareExpert(env, profile, np.random.default_rng(42))
        env.rng.bit_generator.state = np.random.default_rng(3).bit_generator.state
        env.reset()
        expert.reset()
        actions = []
        for _ in range(40):
            actions.append(expert.act())
            env.step(actions[-1])
        runs.append(np.asarray(actions))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("tier", TIERS)
def test_each_tier_runs_an_episode(env: Any, tier: Tier) -> None:
    expert = SquareExpert(env, sample_operator(tier, 0), np.random.default_rng(1))
    ok, steps, actions = _episode(env, expert, seed=1, cap=500)
    assert 0 < len(actions) <= 500
    assert expert.grasp_attempts >= 1
    if tier in ("proficient", "better"):
        assert ok and steps < 400


def test_expert_rejects_a_gymnasium_style_object() -> None:
    with pytest.raises(TypeError, match="robosuite env"):
        SquareExpert(object(), EXPERT, np.random.default_rng(0))
    with pytest.raises(TypeError, match="OperatorProfile"):
        SquareExpert(object(), "expert", np.random.default_rng(0))  # type: ignore[arg-type]
