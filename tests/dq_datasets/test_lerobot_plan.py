"""The export's plan (metadata only) and its per-episode preparation, on a tiny synthetic file."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from dq_datasets.hdf5 import DemoReads, RobomimicReader
from dq_datasets.lerobot.episode import frame_columns, read_episode, sidecar_steps
from dq_datasets.lerobot.plan import ArraySpec, ExportOptions, make_plan
from dq_datasets.lerobot.testing import SQUARE_OBS, synth_square
from dq_datasets.schema import MalformedDatasetError


@pytest.fixture(scope="module")
def src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("plan") / "s.hdf5"
    synth_square(path, demos=3, steps=6, image=(4, 5))
    return path


def test_plan_reads_no_array(src: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_: object, **__: object) -> None:
        raise AssertionError("the plan must decide from metadata only")

    monkeypatch.setattr(DemoReads, "arrays", refuse)
    monkeypatch.setattr(RobomimicReader, "array", refuse)
    with RobomimicReader(src) as r, DemoReads(r, r.demos()) as reads:
        plan = make_plan(r, reads, r.demos(), ExportOptions(precision="float32", state_keys=("robot0_eef_pos", "object"), images_as="png"))
    assert plan.float_dtype == np.float32
    assert plan.state_slices == {"robot0_eef_pos": (0, 3), "object": (3, 17)}
    assert plan.features["observation.state"]["shape"] == [17] and plan.features["observation.environment_state"]["shape"] == [14]
    assert plan.image_keys == {"agentview_image": "observation.images.agentview"}
    assert plan.obs["agentview_image"] == ArraySpec(np.dtype(np.uint8), (4, 5, 3))
    # float32 features: every float64 obs key travels whole in the sidecar (state keys too); the image (PNG) does not.
    assert {k for k in plan.steps if k.startswith("obs/")} == {f"obs/{k}" for k in SQUARE_OBS}
    assert plan.steps["actions"] == ArraySpec(np.dtype("<f8"), (7,)) and plan.steps["states"] == ArraySpec(np.dtype("<f8"), (45,))
    assert plan.steps["successes"].dtype == np.bool_ and plan.steps["task_stages"].shape == ()
    layout = plan.layout_json()
    assert layout["obs_shapes"]["object"] == [14] and layout["fields"] == {"actions": "<f8", "rewards": "<f8", "dones": "<i8"}


def test_float64_plan_keeps_only_what_lerobot_lacks(src: Path) -> None:
    with RobomimicReader(src) as r, DemoReads(r, r.demos()) as reads:
        plan = make_plan(r, reads, r.demos(), ExportOptions(images_as="png"))
    covered = {"robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object", "agentview_image"}
    assert {k for k in plan.steps if k.startswith("obs/")} == {f"obs/{k}" for k in SQUARE_OBS if k not in covered}
    assert "actions" not in plan.steps and "rewards" not in plan.steps  # float64 features hold them exactly


def test_episode_columns_by_hand(src: Path) -> None:
    with RobomimicReader(src) as r, DemoReads(r, r.demos()) as reads:
        plan = make_plan(r, reads, r.demos(), ExportOptions(fps=4, images_as="png"))
        ep = read_episode(reads, plan, "demo_1")
        expected_obj = r.array("demo_1", "obs/object")
    cols = frame_columns(plan, ep, index=1, start=6)
    assert cols["timestamp"].tolist() == [0.0, 0.25, 0.5, 0.75, 1.0, 1.25]  # frame / fps
    assert cols["index"].tolist() == [6, 7, 8, 9, 10, 11] and set(cols["episode_index"].tolist()) == {1}
    assert cols["next.done"].tolist() == [False] * 5 + [True]
    assert np.array_equal(cols["observation.state"][:, 9:23], expected_obj)  # object after eef_pos(3) quat(4) gripper(2)
    steps, absent = sidecar_steps(plan, ep, str(src))
    assert absent == [] and steps["states"].shape == (6, 45)
    ep.fields.pop("states")
    steps, absent = sidecar_steps(plan, ep, str(src))
    assert absent == ["states"] and not steps["states"].any()  # zeros stand in, import drops them


def test_episode_that_differs_from_the_plan_is_refused(src: Path, tmp_path: Path) -> None:
    with RobomimicReader(src) as r, DemoReads(r, r.demos()) as reads:
        plan = make_plan(r, reads, r.demos(), ExportOptions(images_as="png"))
        other = ArraySpec(np.dtype("<f4"), (14,))
        plan = dataclasses.replace(plan, obs={**plan.obs, "object": other})
        with pytest.raises(MalformedDatasetError, match=r"obs/object: float64\[14\] differs from the first demo's <f4\[14\]") as exc:
            read_episode(reads, plan, "demo_2")
    assert exc.value.demo == "demo_2"
