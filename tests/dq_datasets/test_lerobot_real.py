"""Checks by LeRobot 0.4.4 itself, in its isolated environment (tools/lerobot_env.sh builds it on first use).

Marked ``lerobot``. If the environment cannot be built these tests FAIL; set DQ_SKIP_LEROBOT=1
to skip them instead. DQ_LEROBOT_CHECK_FILE=<file.hdf5> also checks the export of that file.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from dq_datasets.hdf5 import RobomimicReader
from dq_datasets.lerobot import export_lerobot, import_lerobot
from dq_datasets.lerobot.testing import synth_square

# The first test may build the environment (minutes; 157 s and 8.1 GB here): allow for it.
pytestmark = [pytest.mark.lerobot, pytest.mark.timeout(2400)]


@pytest.fixture(scope="module")
def drv(lerobot_driver: ModuleType) -> ModuleType:
    return lerobot_driver


def _check(drv: ModuleType, python: Path, src: Path, tmp: Path, episodes: list[int], **kw) -> dict:
    out = tmp / "lerobot"
    export_lerobot(src, out, **{"images_as": "png", **kw})
    drv.write_expected(src, tmp / "expected.npz")
    result = drv.check_export(python, out, tmp / "expected.npz", episodes)
    assert result["ok"], result.get("error")
    return result


def test_lerobot_reads_our_export(drv: ModuleType, lerobot_python: Path, tmp_path: Path) -> None:
    src = tmp_path / "square.hdf5"
    frames = synth_square(src, demos=6, steps=30, jitter=0.3, image=(12, 16))
    result = _check(drv, lerobot_python, src, tmp_path, [1, 4])
    assert result["lerobot"] == "0.4.4" and result["frames"] == frames and result["episodes"] == 6
    assert "observation.images.agentview" in result["features"] and result["subset_frames"] > 0


def test_lerobot_reads_split_files(drv: ModuleType, lerobot_python: Path, tmp_path: Path) -> None:
    src = tmp_path / "square.hdf5"
    synth_square(src, demos=5, steps=40)
    _check(drv, lerobot_python, src, tmp_path, [0, 3], data_files_size_in_mb=0.02, chunks_size=2)


def test_import_of_a_dataset_lerobot_wrote(drv: ModuleType, lerobot_python: Path, tmp_path: Path) -> None:
    src = tmp_path / "square.hdf5"
    synth_square(src, demos=4, steps=12, image=(8, 8))
    drv.write_input(src, tmp_path / "in.npz")
    written = drv.lerobot_write(lerobot_python, tmp_path / "native", tmp_path / "in.npz", dtype="float32")
    assert written["ok"], written.get("error")
    report = import_lerobot(tmp_path / "native", tmp_path / "back.hdf5")
    assert not report.exact and any("states" in x for x in report.lacks)
    with RobomimicReader(src) as a, RobomimicReader(tmp_path / "back.hdf5") as b:
        assert b.demos() == a.demos()
        for d in a.demos():
            state = np.concatenate([a.array(d, f"obs/{k}") for k in ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object")], axis=1)
            assert np.allclose(b.array(d, "obs/state"), state.astype(np.float32))
            assert np.allclose(b.array(d, "actions"), a.array(d, "actions").astype(np.float32))
            assert np.array_equal(b.array(d, "dones"), a.array(d, "dones"))
            assert np.array_equal(b.array(d, "obs/agentview_image"), a.array(d, "obs/agentview_image"))
        assert b.metadata("demo_0")["task"].startswith("Pick up the square nut")


# LeRobot's and DQ's decodings of the same AV1 stream (both dav1d, both swscale to RGB): measured
# identical; the bound allows one or two levels of a different colour conversion. Against the
# source, the codec's error (about 3 levels on average on these 32x32 frames).
DQ_DECODING_BOUND = 2.0
SOURCE_MEAN_BOUND = 6.0


def test_lerobot_decodes_our_video_export(drv: ModuleType, lerobot_python: Path, rendered_square: Path, tmp_path: Path) -> None:
    out = tmp_path / "lerobot"
    export_lerobot(rendered_square, out)
    import_lerobot(out, tmp_path / "decoded.hdf5")  # DQ's own decoding, for LeRobot's frames to match
    drv.write_expected(rendered_square, tmp_path / "expected.npz", decoded=tmp_path / "decoded.hdf5")
    result = drv.check_export(lerobot_python, out, tmp_path / "expected.npz", [1, 2],
                              video_mean_tol=SOURCE_MEAN_BOUND, video_dq_tol=DQ_DECODING_BOUND)
    assert result["ok"], result.get("error")
    video = result["video"]["observation.images.agentview"]
    assert video["frames"] == result["frames"] == 34 and result["subset_frames"] == 20
    assert video["dq_max_abs"] <= DQ_DECODING_BOUND and 0 < video["source_mean_abs"] <= SOURCE_MEAN_BOUND


def test_import_of_a_video_dataset_lerobot_wrote(drv: ModuleType, lerobot_python: Path, rendered_square: Path, tmp_path: Path) -> None:
    drv.write_input(rendered_square, tmp_path / "in.npz")
    written = drv.lerobot_write(lerobot_python, tmp_path / "native", tmp_path / "in.npz", video=True)
    assert written["ok"], written.get("error")
    report = import_lerobot(tmp_path / "native", tmp_path / "back.hdf5")
    assert not report.exact and any("decoded from video" in n for n in report.notes)
    with RobomimicReader(rendered_square) as a, RobomimicReader(tmp_path / "back.hdf5") as b:
        for d in a.demos():
            src, got = a.array(d, "obs/agentview_image"), b.array(d, "obs/agentview_image")
            assert got.shape == src.shape and np.abs(got.astype(int) - src.astype(int)).mean() <= SOURCE_MEAN_BOUND
            assert np.allclose(b.array(d, "actions"), a.array(d, "actions").astype(np.float32))


@pytest.mark.skipif(not os.environ.get("DQ_LEROBOT_CHECK_FILE"), reason="DQ_LEROBOT_CHECK_FILE not set")
def test_lerobot_reads_given_file(drv: ModuleType, lerobot_python: Path, tmp_path: Path) -> None:
    src = Path(os.environ["DQ_LEROBOT_CHECK_FILE"])
    _check(drv, lerobot_python, src, tmp_path, [0])
