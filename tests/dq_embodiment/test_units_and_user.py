"""Unit conversions (radians from degrees and from LeRobot's normalised units with a calibration) and user files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from dq_embodiment.lerobot import embodiment_from_info
from dq_embodiment.robots import SO101
from dq_embodiment.schema import ActionKind
from dq_embodiment.units import TICKS_PER_TURN, Unit, UnitsUnknown, read_calibration, to_radians
from dq_embodiment.user import UserFileError, apply_user_file
from dq_errors import UnreadableInput


def _lerobot_degrees(raw: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """LeRobot's DEGREES mode, written from ROBOTS.md's formula: (raw - mid) * 360 / 4095."""
    return (raw - (lo + hi) / 2) * 360 / TICKS_PER_TURN


def _lerobot_m100(raw: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return 200 * (np.clip(raw, lo, hi) - lo) / (hi - lo) - 100


def test_range_m100_100_to_radians_equals_lerobots_degrees_of_the_same_ticks(tmp_path: Path) -> None:
    cal = {"shoulder_pan": {"id": 1, "drive_mode": 0, "homing_offset": 12, "range_min": 758, "range_max": 3292},
           "elbow_flex": {"id": 3, "drive_mode": 1, "homing_offset": 0, "range_min": 1000, "range_max": 3000}}
    path = tmp_path / "follower.json"
    path.write_text(json.dumps(cal))
    c = read_calibration(path)
    raw = np.random.default_rng(0).uniform(1000, 3000, size=(50, 2))
    normalised = np.column_stack([_lerobot_m100(raw[:, 0], 758, 3292), -_lerobot_m100(raw[:, 1], 1000, 3000)])
    expected = np.deg2rad(np.column_stack([_lerobot_degrees(raw[:, 0], 758, 3292), _lerobot_degrees(raw[:, 1], 1000, 3000)]))
    got = to_radians(normalised, Unit.RANGE_M100_100, c, ["shoulder_pan.pos", "elbow_flex.pos"])
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert c.motor("left_shoulder_pan.pos").range_min == 758  # bimanual names find the arm's motor


def test_without_calibration_normalised_units_are_not_guessed() -> None:
    with pytest.raises(UnitsUnknown, match="calibration"):
        to_radians(np.zeros((3, 5)), Unit.RANGE_M100_100)
    with pytest.raises(UnitsUnknown, match="range_0_100"):
        to_radians(np.zeros(3), Unit.RANGE_0_100)
    np.testing.assert_allclose(to_radians(np.array([90.0]), Unit.DEG), [math.pi / 2])


@pytest.mark.parametrize("text,match", [("{", "not a readable"), ("[]", "object of motors"),
                                         ('{"a": {"range_min": 5, "range_max": 1}}', "below range_max"),
                                         ('{"a": {"range_max": 1}}', "range_min")])
def test_bad_calibration_files_are_typed_errors_naming_the_file(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "cal.json"
    p.write_text(text)
    with pytest.raises(UnreadableInput, match=match) as info:
        read_calibration(p)
    assert str(p) in str(info.value)


def test_user_file_overrides_units_and_rate(tmp_path: Path) -> None:
    info = {"robot_type": "so101_follower", "fps": 30, "features": {
        "action": {"shape": [6], "names": [f"{j}.pos" for j in (*SO101.joint_names, "gripper")]},
        "observation.state": {"shape": [6], "names": None}}}
    p = tmp_path / "robot.toml"
    p.write_text('joint_unit = "deg"\nrate_hz = 25\n')
    e = apply_user_file(embodiment_from_info(info), p)
    assert e.rate_hz == 25.0
    assert e.action_field(ActionKind.ABS_JOINT_POS).unit is Unit.DEG
    assert e.action_field(ActionKind.ABS_JOINT_POS).low == ()  # the +-100 range does not carry over to degrees
    assert e.action_field(ActionKind.GRIPPER_CONTINUOUS).unit is Unit.RANGE_0_100


def test_user_file_describes_a_whole_robot(tmp_path: Path) -> None:
    p = tmp_path / "arm.toml"
    p.write_text("""name = "two_link"\nrate_hz = 50\n[[arms]]\nname = ""\njoints = ["a", "b"]\nlower = [-1, -2]\n"""
                 """upper = [1, 2]\nrated_speed = [3, 3]\n[[action]]\nname = "joints"\nstart = 0\nstop = 2\n"""
                 """kind = "abs_joint_pos"\nunit = "rad"\n""")
    e = apply_user_file(None, p)
    assert e.name == "two_link" and e.action_dim == 2 and e.joint_limits.tolist() == [[-1, 1], [-2, 2]]


@pytest.mark.parametrize("text,match", [("name = ", "not a readable TOML"), ("colour = 1", "unknown keys"),
                                         ('joint_unit = "furlong"', "not one of"),
                                         ('name = "x"\n[[action]]\nname = "a"\nstart = 0\nstop = 1\nkind = "warp"', "not one of"),
                                         ('name = "x"\n[[arms]]\njoints = ["a"]\nlower = [1, 2]', "need 1 values")])
def test_bad_user_files_are_typed_errors(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "robot.toml"
    p.write_text(text)
    with pytest.raises(UserFileError, match=match):
        apply_user_file(embodiment_from_info({"robot_type": "so101", "features": {"action": {"shape": [6]}}}), p)
