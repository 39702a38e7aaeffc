"""The suite's task table is the one both the env suite and the dataset layer read, and a LeRobot
folder's task and robot come from its info.json directly."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dq_datasets.lerobot.native import native_robot, native_task
from dq_datasets.tasks import KNOWN_TASKS, UnknownTaskError
from dq_embodiment.tasks import SUITE_TASKS


def test_envs_and_dataset_layer_read_the_one_table():
    import gymnasium as gym

    import dq_envs
    from dq_envs.config import TASKS

    assert TASKS is SUITE_TASKS and dq_envs.TASKS is SUITE_TASKS
    assert gym.spec("DQ/Square-v0").max_episode_steps == SUITE_TASKS["Square"].default_horizon == 400
    # control_freq stays an int: it goes into robosuite's env_kwargs, and from there into files, as is
    assert all(type(t.control_freq) is int for t in SUITE_TASKS.values())
    for t in SUITE_TASKS.values():
        for new in (True, False):
            d = KNOWN_TASKS[(t.robosuite_env, new)]
            assert (d.robot, d.default_horizon, d.control_freq, d.workspace) == (t.robot, t.default_horizon, 20.0, t.workspace)
            assert d.object_dim == t.object_dim and d.object_layout == t.layout(new)


def test_object_layouts_by_robosuite_version():
    sq, lift, can = SUITE_TASKS["Square"], SUITE_TASKS["Lift"], SUITE_TASKS["Can"]
    assert KNOWN_TASKS[("NutAssemblySquare", True)].object_slice("object_pos") == slice(7, 10)
    assert KNOWN_TASKS[("NutAssemblySquare", False)].object_slice("object_pos") == slice(0, 3)
    assert KNOWN_TASKS[("PickPlaceCan", False)].object_slice("object_quat") == slice(3, 7)
    assert lift.layout(new=False) == lift.layout(new=True) and lift.object_dim == 10
    assert sq.object_dim == can.object_dim == 14


ROOT = Path("folder")


def _info(**extra):
    return {"codebase_version": "v3.0", "fps": 15, "robot_type": "Panda", "features": {}, **extra}


@pytest.mark.parametrize("carry", [lambda e: e, json.dumps])  # an object, or robomimic's JSON text
def test_a_folder_carrying_env_args_has_their_task_and_robot(carry):
    env = {"env_name": "NutAssemblySquare", "env_version": "1.5.2", "type": 1, "env_kwargs": {"control_freq": 10}}
    info = _info(env_args=carry(env))
    task = native_task(info, ROOT)
    assert task.env_name == "NutAssemblySquare" and task.control_freq == 10.0 and task.object_slice("object_pos") == slice(7, 10)
    assert native_robot(info, ROOT).rate_hz == 10.0  # the carried rate, not the folder's fps


def test_a_folder_without_env_args_has_no_task_and_its_robot_type_at_its_fps():
    with pytest.raises(UnknownTaskError, match="folder: a LeRobot folder without robomimic env_args"):
        native_task(_info(), ROOT)
    robot = native_robot(_info(), ROOT)
    assert robot.name == "Panda" and robot.rate_hz == 15.0
