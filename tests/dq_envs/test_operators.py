"""Tests for the scripted Square expert and the operator model (real simulator)."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from dq_envs.operators import square_expert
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
    [("speed_cap", -1), ("fine_speed_cap", -1), ("pos_gain", -1), ("inertia", +1),
     ("lag_steps", +1), ("hesitate_prob", +1), ("premature_close_prob", +1),
     ("fidget_prob", +1), ("give_up_prob", +1), ("max_grasps", -1)],
)
def test_profiles_are_ordered_by_tier(field: str, direction: int) -> None:
    tiers: tuple[Tier, ...] = ("better", "okay", "worse")
    means = [np.mean([getattr(sample_operator(tier, s), field) for s in range(12)])
             for tier in tiers]
    assert all(direction * (b - a) > 0 for a, b in itertools.pairwise(means)), (field, means)


def test_style_does_not_depend_on_the_tier() -> None:
    # Habits (hand steadiness, heights, tilt, placement habit) come from one range for every MH
    # tier: over many operators their spread is alike, and each tier spans most of the range.
    tiers: tuple[Tier, ...] = ("better", "okay", "worse")
    for field in ("approach_height", "carry_height", "noise_corr"):
        lows, highs = [], []
        for tier in tiers:
            v = [getattr(sample_operator(tier, s), field) for s in range(30)]
            lows.append(min(v))
            highs.append(max(v))
        assert max(lows) < min(highs), (field, lows, highs)
        assert max(highs) - min(highs) < 0.3 * (max(highs) - min(lows)), (field, lows, highs)
    prefs = [sample_operator("okay", s).place_yaw_pref for s in range(30)]
    assert all(p is not None and -np.pi <= p < np.pi for p in prefs)
    assert np.ptp([p for p in prefs if p is not None]) > np.pi  # habits differ between operators
    # The PH-like proficient operator keeps the expert's habits: no tilt, shortest turns.
    prof = sample_operator("proficient", 0)
    assert prof.place_yaw_pref is None and prof.tilt == (0.0, 0.0)


def test_hand_steadiness_is_a_habit_in_two_bands_scaled_by_practice() -> None:
    # Every tier has steady and shaky hands (the index picks the band: one of each per tier in a
    # recipe); practice scales the level, so a worse operator's hand is shakier than a better
    # one's in the same band, and any shaky hand is shakier than any steady one.
    tiers: tuple[Tier, ...] = ("better", "okay", "worse")
    steady = {t: [sample_operator(t, s, 1).noise_prop for s in range(20)] for t in tiers}
    shaky = {t: [sample_operator(t, s, 2).noise_prop for s in range(20)] for t in tiers}
    assert max(max(v) for v in steady.values()) < min(min(v) for v in shaky.values())
    for band in (steady, shaky):
        assert np.mean(band["better"]) < np.mean(band["worse"]), band
    drawn = [sample_operator("okay", s).noise_prop for s in range(40)]  # no index: band drawn
    assert min(drawn) < 0.1 < 0.2 < max(drawn)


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
    with pytest.raises(ValueError, match="give_up_prob"):
        OperatorProfile(give_up_prob=-0.1)
    with pytest.raises(ValueError, match="noise_corr"):
        OperatorProfile(noise_corr=1.0)
    with pytest.raises(ValueError, match="tilt"):
        OperatorProfile(tilt=(0.3, 0.0))
    with pytest.raises(ValueError, match="max_grasps"):
        OperatorProfile(max_grasps=0)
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
        if expert.gave_up:  # the operator abandoned the attempt
            return False, step + 1, np.asarray(actions)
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


def test_operator_gives_up_after_a_fumble(env: Any) -> None:
    # Aimed 2.5 cm beside the handle and never corrected: the fingers close on nothing beside
    # it (a fumble), and an operator who always gives up then ends the attempt, failed.
    clumsy = dataclasses.replace(EXPERT, aim_bias=(0.0, 0.025), correction=0.01, give_up_prob=1.0)
    expert = SquareExpert(env, clumsy, np.random.default_rng(0))
    ok, steps, _ = _episode(env, expert, seed=2, cap=300)
    assert not ok and expert.done and expert.gave_up and expert.phase is Phase.GAVE_UP
    assert steps < 300 and expert.grasp_attempts == 1
    # The fingers are still closing when the grasp wait ends: the empty hand shows in the lift.
    assert expert.fumbles == ["lift"]


def test_operator_runs_out_of_patience(env: Any) -> None:
    # Each premature close uses up a grasp attempt; with no give-up chance the operator goes on
    # until out of patience.
    hasty = dataclasses.replace(EXPERT, premature_close_prob=1.0, give_up_prob=0.0, max_grasps=2)
    expert = SquareExpert(env, hasty, np.random.default_rng(0))
    ok, _, actions = _episode(env, expert, seed=3, cap=400)
    assert not ok and expert.gave_up and expert.grasp_attempts == 2
    assert len(expert.fumbles) == 2
    assert np.count_nonzero(np.diff(np.sign(actions[:, 6]))) == 4  # two closes, two reopens


def test_placement_habit_sets_the_planned_hand_yaw(env: Any) -> None:
    # Whatever the nut's start yaw, an operator with a placement habit plans to place with the
    # hand turned close to it: the four grasp-and-placement choices are pi/2 apart, and the plan
    # is one of the two nearest the habit (the nearest when the wrist's range allows). Without a
    # habit the plan follows the nut.
    def mismatch(profile: OperatorProfile, pref: float) -> np.ndarray:
        out = []
        for seed in range(12):
            env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
            env.reset()
            expert = SquareExpert(env, profile, np.random.default_rng(seed))
            out.append(abs((expert.planned_place_yaw - pref + np.pi) % (2 * np.pi) - np.pi))
        return np.asarray(out)

    for pref in (-2.0, 1.0):
        habit = mismatch(dataclasses.replace(EXPERT, place_yaw_pref=pref), pref)
        free = mismatch(EXPERT, pref)
        assert habit.max() <= 3 * np.pi / 4 + 1e-6, (pref, habit.round(2))
        assert habit.mean() < 0.6 * free.mean(), (pref, habit.round(2), free.round(2))
    # And the habit is followed through: a full episode places with the planned yaw.
    expert = SquareExpert(env, dataclasses.replace(EXPERT, place_yaw_pref=1.0), np.random.default_rng(0))
    ok, _, _ = _episode(env, expert, seed=4, cap=400)
    assert ok and abs(expert._seen.yaw - expert.planned_place_yaw) < 0.3


def test_operator_adapts_when_the_carry_stalls(env: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    # Far out over the peg the Panda's elbow can reach its straight limit, where holding the hand
    # vertical and moving it back are one infeasible command for the OSC: the hand stops short of
    # the peg. This better operator meets that in episode 13; it then stops correcting the hand's
    # tilt and places the nut. Without that adaptation it stays in CARRY until the horizon.
    profile = sample_operator("better", 0, 1)
    expert = SquareExpert(env, profile, np.random.default_rng(13))
    ok, steps, _ = _episode(env, expert, seed=13, cap=500)
    assert ok and steps < 400 and expert._tilt_free, (ok, steps)
    monkeypatch.setattr(square_expert, "_CARRY_STALL_STEPS", 10**9)
    stuck = SquareExpert(env, profile, np.random.default_rng(13))
    ok, steps, _ = _episode(env, stuck, seed=13, cap=500)
    assert not ok and steps == 500 and stuck.phase is Phase.CARRY, (
        "episode 13 no longer stalls without the adaptation: pick an episode that does", ok, steps)


def test_operator_not_over_the_handle_lines_up_again(env: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    # When a descent runs out of time with the hand still not over the handle, the operator backs
    # off for a new grasp attempt instead of closing beside the handle. With the descent cut to 3
    # steps this shaky worse hand is not yet over the handle in episode 0; out of patience after
    # one attempt it gives up without ever closing the gripper and without a fumble.
    monkeypatch.setattr(square_expert, "_DESCEND_STEPS", 3)
    shaky = dataclasses.replace(sample_operator("worse", 0, 2), noise_floor=0.05, max_grasps=1,
                                premature_close_prob=0.0, early_lift_prob=0.0, fidget_prob=0.0,
                                hesitate_prob=0.0)
    expert = SquareExpert(env, shaky, np.random.default_rng(0))
    ok, _, actions = _episode(env, expert, seed=0, cap=200)
    assert not ok and expert.gave_up and expert.realigns == 1 and expert.fumbles == []
    assert np.all(actions[:, 6] < 0)  # never closed


def test_expert_rejects_a_gymnasium_style_object() -> None:
    with pytest.raises(TypeError, match="robosuite env"):
        SquareExpert(object(), EXPERT, np.random.default_rng(0))
    with pytest.raises(TypeError, match="OperatorProfile"):
        SquareExpert(object(), "expert", np.random.default_rng(0))  # type: ignore[arg-type]
