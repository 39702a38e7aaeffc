"""The embodiment DQ reads from a LeRobot folder's info.json: robots, names in every shape, units, openpi keys."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dq_embodiment.lerobot import detect_joint_unit, embodiment_from_info, feature_names
from dq_embodiment.robots import SO101, VIPERX
from dq_embodiment.schema import ActionKind, FieldNotFound, Role
from dq_embodiment.units import Unit

SO_NAMES = [f"{j}.pos" for j in (*SO101.joint_names, "gripper")]


def _info(robot_type: str | None, action_names, width: int, state: bool = True, key: str = "action",
          state_key: str = "observation.state", fps: int = 30) -> dict:
    feats = {key: {"dtype": "float32", "shape": [width], "names": action_names}}
    if state:
        feats[state_key] = {"dtype": "float32", "shape": [width], "names": action_names}
    return {"robot_type": robot_type, "fps": fps, "features": feats}


@pytest.mark.parametrize("names", [SO_NAMES, [SO_NAMES], {"motors": SO_NAMES}, None, ["action"]])
def test_so101_names_in_every_shape(names) -> None:
    e = embodiment_from_info(_info("so101_follower", names, 6))
    assert e.known and e.name == "so101" and e.action_dim == 6
    joints = e.action_field(ActionKind.ABS_JOINT_POS)
    assert joints.cols == slice(0, 5) and joints.names == tuple(SO101.joint_names)
    assert e.action_field(ActionKind.GRIPPER_CONTINUOUS).cols == slice(5, 6)
    assert e.obs_field(Role.JOINT_POS).key == "observation.state"
    if not isinstance(names, (list, dict)) or names == ["action"]:
        assert any("no column names" in n for n in e.notes)
    else:
        assert not any("no column names" in n for n in e.notes)


def test_feature_names_rejects_placeholders_and_counts() -> None:
    assert feature_names({"shape": [2], "names": ["a", "b"]}) == ["a", "b"]
    assert feature_names({"shape": [2], "names": ["actions"]}) is None
    assert feature_names({"shape": [2], "names": {"motors": ["a", "b"], "other": ["c"]}}) is None
    assert feature_names({"shape": [2, 3], "names": ["a", "b"]}) is None


def test_columns_out_of_order_are_found_by_name() -> None:
    names = [SO_NAMES[5], *SO_NAMES[:5]]  # gripper first
    e = embodiment_from_info(_info("so100_follower", names, 6))
    assert e.name == "so100"
    assert e.action_field(ActionKind.ABS_JOINT_POS).cols == slice(1, 6)
    assert e.action_field(ActionKind.GRIPPER_CONTINUOUS).cols == slice(0, 1)


def test_bimanual_so_arms() -> None:
    names = [f"{side}_{n}" for side in ("left", "right") for n in SO_NAMES]
    e = embodiment_from_info(_info("bi_so100_follower", names, 12))
    assert [a.name for a in e.arms] == ["left", "right"] and e.name == "bi_so100"
    assert e.action_field(ActionKind.ABS_JOINT_POS, arm="right").cols == slice(6, 11)
    assert e.action_field(ActionKind.GRIPPER_CONTINUOUS, arm="left").cols == slice(5, 6)
    assert len(e.joints) == 10 and np.isfinite(e.rated_speeds).all()


def test_units_from_statistics() -> None:
    info = _info("so101_follower", SO_NAMES, 6)
    within = {"action": {"min": [-99.0] * 6, "max": [99.5] * 6}}
    beyond = {"action": {"min": [-99.0] * 6, "max": [99.0, 120.0, 0, 0, 0, 99]}}
    grip_only = {"action": {"min": [0.0] * 6, "max": [10, 10, 10, 10, 10, 150.0]}}  # the gripper is not a body joint
    assert embodiment_from_info(info, within).action[0].unit is Unit.RANGE_M100_100
    assert embodiment_from_info(info, beyond).action[0].unit is Unit.DEG
    assert embodiment_from_info(info, grip_only).action[0].unit is Unit.RANGE_M100_100
    unit, why = detect_joint_unit(None, ["action"], [0, 1])
    assert unit is Unit.RANGE_M100_100 and "no statistics" in why


def test_aloha_two_viperx_arms_in_radians() -> None:
    names = [f"{s}_{j}" for s in ("left", "right") for j in (*VIPERX.joint_names, "gripper")]
    e = embodiment_from_info(_info("aloha", {"motors": names}, 14, fps=50))
    assert e.rate_hz == 50.0 and e.action[0].unit is Unit.RAD
    assert e.action_field(ActionKind.GRIPPER_CONTINUOUS, arm="right").cols == slice(13, 14)
    assert e.action_field(ActionKind.GRIPPER_CONTINUOUS, arm="right").unit is Unit.UNIT_INTERVAL


def test_openpi_keys_libero_and_droid() -> None:
    libero = {"robot_type": "panda", "fps": 10, "features": {
        "actions": {"dtype": "float32", "shape": [7], "names": ["actions"]},
        "state": {"dtype": "float32", "shape": [8], "names": ["state"]},
        "image": {"dtype": "image", "shape": [256, 256, 3]}}}
    e = embodiment_from_info(libero)
    assert e.name == "panda_libero" and e.action_field(ActionKind.GRIPPER_BINARY).cols == slice(6, 7)
    assert e.obs_field(Role.EEF_POS).key == "state" and e.rate_hz == 10.0
    droid = {"robot_type": "panda", "fps": 15, "features": {
        "actions": {"dtype": "float32", "shape": [8]}, "joint_position": {"dtype": "float32", "shape": [7]},
        "gripper_position": {"dtype": "float32", "shape": [1]}}}
    d = embodiment_from_info(droid)
    assert d.name == "franka_droid" and d.action_field(ActionKind.JOINT_VEL).unit is Unit.RAD_PER_S
    assert d.obs_field(Role.JOINT_POS).key == "joint_position"


def test_unknown_robot_gets_columns_from_names_and_says_so() -> None:
    names = ["kLeftHip.q", "arm_a.pos", "arm_b.pos", "gripper.pos", "x.vel"]
    e = embodiment_from_info(_info("unitree_g1", names, 5))
    assert not e.known and "robot unknown" in e.notes[0] and "unitree_g1" in e.notes[0]
    kinds = [(f.start, f.stop, f.kind) for f in e.action]
    assert kinds == [(0, 1, ActionKind.OTHER), (1, 3, ActionKind.ABS_JOINT_POS), (3, 4, ActionKind.GRIPPER_CONTINUOUS),
                     (4, 5, ActionKind.OTHER)]
    # A known robot_type whose columns do not match its layout is not forced into it.
    odd = embodiment_from_info(_info("so101_follower", ["a", "b", "c"], 3))
    assert not odd.known and "do not match" in odd.notes[0]


def test_no_action_feature_is_a_typed_error_naming_the_folder() -> None:
    with pytest.raises(FieldNotFound, match="set.*no action feature"):
        embodiment_from_info({"fps": 30, "features": {"observation.state": {"shape": [3]}}}, source="set")


def test_rate_only_from_a_positive_fps() -> None:
    assert embodiment_from_info(_info("so101", SO_NAMES, 6, fps=0)).rate_hz is None
    assert math.isclose(embodiment_from_info(_info("so101", SO_NAMES, 6, fps=12)).rate_hz or 0, 12.0)


def test_any_info_json_gives_an_embodiment_or_a_typed_error() -> None:
    """Seeded random feature specs (shapes, names, robot types, statistics of every JSON type)."""
    import random

    from dq_errors import DQError

    vals = [None, 0, -1, 6, 7, 8, 14, 2.5, True, "x", "6", [], [6], [7], [0], [-3], ["6"], [6, 2], {}, {"motors": ["a"]},
            SO_NAMES, [SO_NAMES], {"motors": SO_NAMES}, [1] * 6, ["gripper"] * 7, [float("nan")] * 6]
    keys = ["action", "actions", "observation.state", "state", "joint_position", "gripper_position", "image"]
    types = [None, "", "so101_follower", "bi_so100_follower", "koch", "aloha", "panda", "droid", "x", 5, ["so101"]]
    rng = random.Random(0)
    for _ in range(3000):
        feats: dict = {}
        for k in rng.sample(keys, rng.randint(0, len(keys))):
            spec: dict = {"dtype": rng.choice(["float32", "video", 3, None])}
            if rng.random() < 0.9:
                spec["shape"] = rng.choice(vals)
            if rng.random() < 0.8:
                spec["names"] = rng.choice(vals)
            feats[k] = spec if rng.random() < 0.95 else rng.choice(vals)
        info = {"robot_type": rng.choice(types), "fps": rng.choice([30, 0, None, "30", float("nan"), True]), "features": feats}
        stats = rng.choice([None, {}, {"action": {"min": rng.choice(vals), "max": rng.choice(vals)}}, {"action": 5}])
        try:
            e = embodiment_from_info(info, stats)
        except DQError:
            continue
        assert e.action_dim >= 1 and all(f.stop <= e.action_dim for f in e.action)


def test_an_unknown_bimanual_robot_gets_its_arms_from_the_left_right_prefixes() -> None:
    names = ["left_j1.pos", "left_j2.pos", "left_gripper.pos", "right_j1.pos", "right_j2.pos", "right_gripper.pos", "base.vel"]
    e = embodiment_from_info(_info("bi_piper", names, 7))
    assert not e.known and [a.name for a in e.arms] == ["left", "right"]
    assert [j.name for j in e.arm("right").joints] == ["right_j1.pos", "right_j2.pos"]
    assert e.action_field(ActionKind.ABS_JOINT_POS, arm="left").cols == slice(0, 2)
    assert e.action_field(ActionKind.GRIPPER_CONTINUOUS, arm="right").cols == slice(5, 6)
    assert e.obs_field(Role.JOINT_POS, arm="right").cols == slice(3, 5)
