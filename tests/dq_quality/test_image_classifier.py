"""Gate 4's image success classifier on frames the real simulator renders from recorded episodes."""

from __future__ import annotations

import dataclasses
import json
import shutil
import struct
import subprocess

import numpy as np
import pytest

from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter
from dq_datasets.schema import EpisodeRecord
from dq_datasets.tasks import task_descriptor
from dq_quality import PipelineOptions, load_preset, run_pipeline
from dq_quality.classifier import (
    ClassifierFileError,
    LowDimSuccessClassifier,
    SuccessClassifier,
    holdout_split,
    load_classifier,
)
from dq_quality.classifier_compare import LabelledEpisode, compare, failure_kind, labelled_episodes, strata
from dq_quality.image_classifier import ImageOptions, ImageSuccessClassifier
from dq_quality.last_frames import last_frames
from dq_quality.resnet import ResNet18

TINY = ImageOptions(size=32, frames=2, width=8, epochs=15, batch_size=8, shift=0)
TAIL = 6  # steps kept of each recorded episode for the rendered file


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """Tiny networks on a shared 2-core machine: more threads only wait on each other."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def episodes(recorded_set):
    return labelled_episodes([recorded_set], TINY)


@pytest.fixture(scope="module")
def tiny(episodes):
    return ImageSuccessClassifier.fit([e.image for e in episodes], [e.label for e in episodes], TINY, seed=0)


@pytest.fixture(scope="module")
def rendered_tails(recorded_set, tmp_path_factory, python_exe, subprocess_env):
    """The last TAIL steps of each recorded episode (real simulator states), and that file as
    `dq render` writes it (run as a command, in its own process)."""
    d = tmp_path_factory.mktemp("tails")
    tails = d / "tails.hdf5"
    with RobomimicReader(recorded_set) as r, RobomimicWriter(tails, r.env_args) as w:
        for demo in r.demos():
            ep = r.episode(demo)
            arrays = {f.name: getattr(ep, f.name)[-TAIL:] for f in dataclasses.fields(ep)
                      if isinstance(getattr(ep, f.name), np.ndarray)}
            w.add_episode(dataclasses.replace(
                ep, **arrays, obs={k: v[-TAIL:] for k, v in ep.obs.items()},
                next_obs=None if ep.next_obs is None else {k: v[-TAIL:] for k, v in ep.next_obs.items()}))
    out = d / "tails_agentview32.hdf5"
    subprocess.run([python_exe, "-m", "dq_cli.main", "render", str(tails), "--cameras", "agentview", "--size", "32",
                    "--out", str(out)], check=True, capture_output=True, env=subprocess_env)
    return tails, out


# last_frames of the tails file's first demos, rendered in a fresh process: a process that has
# closed a camera env renders wrong frames in every camera env it builds later (seen with
# dq_rollouts.worker.make_env's eviction), and earlier tests of a session may have done so.
_DIRECT = """
import sys
import numpy as np
from dq_datasets.hdf5 import RobomimicReader
from dq_datasets.tasks import task_descriptor
from dq_quality.last_frames import last_frames
with RobomimicReader(sys.argv[1]) as r:
    task = task_descriptor(r.env_args)
    np.save(sys.argv[2], np.stack([last_frames(r.episode(d), task, "agentview", 32, 3) for d in r.demos()[:3]]))
"""


def test_a_tiny_resnet_learns_real_rendered_frames(episodes, tiny):
    assert len(episodes) == 8 and {e.label for e in episodes} == {0.0, 1.0}
    for e in episodes:
        fr = e.image["frames"]
        assert isinstance(fr, np.ndarray) and fr.shape == (2, 32, 32, 3) and fr.dtype == np.uint8
        assert fr.std() > 5  # a rendered scene, not a blank frame
    assert tiny.losses[-1] < tiny.losses[0]
    assert isinstance(tiny, SuccessClassifier)
    p = tiny.predict_proba([e.image for e in episodes])
    assert ((p >= 0.5) == np.array([e.label == 1 for e in episodes])).all(), p
    assert tiny.predict_proba([{"frames": None}])[0] == 0.5  # nothing to look at: the most doubtful call


def test_training_is_seeded(episodes, tiny):
    again = ImageSuccessClassifier.fit([e.image for e in episodes], [e.label for e in episodes], TINY, seed=0)
    feats = [e.image for e in episodes]
    np.testing.assert_array_equal(again.predict_proba(feats), tiny.predict_proba(feats))
    assert again.losses == tiny.losses


def test_stored_frames_are_the_rendered_last_states(rendered_tails, tmp_path, python_exe, subprocess_env):
    tails, rendered = rendered_tails
    subprocess.run([python_exe, "-c", _DIRECT, str(tails), str(tmp_path / "direct.npy")], check=True,
                   capture_output=True, env=subprocess_env)
    direct = np.load(tmp_path / "direct.npy")  # no frames in the tails file: its last states rendered
    assert direct.shape == (3, 3, 32, 32, 3) and direct.std() > 5
    with RobomimicReader(rendered) as b:
        for i, demo in enumerate(b.demos()[:3]):
            stored = last_frames(b.episode(demo), None, "agentview", 32, 3)  # taken from obs/agentview_image
            assert stored is not None
            np.testing.assert_array_equal(direct[i], stored)
    task = task_descriptor({"env_name": "NutAssemblySquare", "env_version": "1.5.2"})
    assert last_frames(EpisodeRecord(obs={}, actions=np.zeros((3, 7)), rewards=np.zeros(3), dones=np.zeros(3)),
                       task, "agentview", 32, 2) is None  # neither frames nor states


def test_save_load_round_trip_gives_the_same_probabilities(episodes, tiny, tmp_path):
    tiny.report = compare(episodes, TINY, holdout=0.5, seed=0)[0].report
    path = tiny.save(tmp_path / "img.safetensors")
    back = load_classifier(path)
    assert isinstance(back, ImageSuccessClassifier) and back.options == TINY and back.report == tiny.report
    feats = [e.image for e in episodes]
    np.testing.assert_array_equal(back.predict_proba(feats), tiny.predict_proba(feats))
    low = LowDimSuccessClassifier.fit([e.lowdim for e in episodes], [e.label for e in episodes])
    assert isinstance(load_classifier(low.save(tmp_path / "low.json")), LowDimSuccessClassifier)


def test_corrupt_or_foreign_files_raise_a_typed_error_naming_the_file(tiny, tmp_path):
    from safetensors.torch import save_file

    good = tiny.save(tmp_path / "good.safetensors").read_bytes()
    cases = {
        "truncated.safetensors": good[: len(good) // 2],
        "pickle.pt": b"\x80\x04\x95" + b"\x00" * 40,
        "zip.pt": b"PK\x03\x04" + b"\x00" * 40,
        "garbage.bin": b"not a model at all",
        "empty.json": b"{}",
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
    save_file({"w": ResNet18(4).fc.weight.detach()}, str(tmp_path / "policy.safetensors"),
              metadata={"format": "dq-policy", "format_version": "1", "dq": "{}"})
    header = json.dumps({"__metadata__": {"format": "dq-success-classifier-image", "format_version": "1",
                                          "dq": json.dumps({"options": {"width": 8}})}}).encode()
    (tmp_path / "no_tensors.safetensors").write_bytes(struct.pack("<Q", len(header)) + header)
    for name in [*cases, "policy.safetensors", "no_tensors.safetensors", "missing.safetensors"]:
        with pytest.raises(ClassifierFileError, match=name.replace(".", r"\.")):
            load_classifier(tmp_path / name)


def test_pipeline_takes_the_image_classifier_through_the_protocol(unlabelled_set, tiny, tmp_path):
    p = tmp_path / "unlabelled.hdf5"
    shutil.copy(unlabelled_set, p)
    t = load_preset("bc").replace(max_rms_jerk=1e9, max_speed_cv=1e9, joint_limit_margin_rad=-1.0,
                                  max_joint_speed_frac=10.0)
    result = run_pipeline(p, PipelineOptions(t, classifier=tiny))
    assert result.verdicts and all(v.success_source == "classifier" and v.p_success is not None
                                   for v in result.verdicts)
    assert len({round(float(v.p_success), 6) for v in result.verdicts if v.p_success is not None}) > 1


def _ep(nut: np.ndarray, stages: list[int] | None) -> EpisodeRecord:
    obj = np.zeros((len(nut), 14))
    obj[:, 7:10] = nut
    n = len(nut)
    return EpisodeRecord(obs={"object": obj}, actions=np.zeros((n, 7)), rewards=np.zeros(n), dones=np.zeros(n),
                         task_stages=None if stages is None else np.asarray(stages))


def test_failure_kinds_come_from_the_final_nut_position_and_the_peg():
    task = task_descriptor({"env_name": "NutAssemblySquare", "env_version": "1.5.2"})
    rest, lifted = [-0.11, 0.17, 0.83], [0.0, 0.1, 0.95]
    path = np.array([rest] * 30 + [lifted] * 10)
    assert failure_kind(_ep(np.vstack([path, [[0.235, 0.095, 0.92]]]), [1] * 30 + [2] * 11), task) == "on_peg"
    assert failure_kind(_ep(np.vstack([path, [[0.30, 0.12, 0.83]]]), None), task) == "beside_peg"
    assert failure_kind(_ep(np.vstack([path, [[0.17, 0.10, 0.88]]]), None), task) == "beside_peg"  # leaning
    assert failure_kind(_ep(np.vstack([path, [[0.0, 0.0, 0.83]]]), None), task) == "other"
    assert failure_kind(_ep(np.array([[-0.11, 0.17, 0.89]] + [rest] * 40), None), task) == "never_lifted"
    assert failure_kind(_ep(path, [1] * 40), task) == "never_lifted"  # the stages say it never lifted
    lift = task_descriptor({"env_name": "Lift", "env_version": "1.5.2"})
    assert failure_kind(_ep(path, None), lift) == "unknown"  # no fixed target


def test_cli_trains_an_image_classifier_on_a_rendered_file(rendered_tails, tmp_path, assert_cli_error):
    from typer.testing import CliRunner

    from dq_cli.main import app

    _, rendered = rendered_tails
    out = tmp_path / "img.safetensors"
    runner = CliRunner()
    args = ["quality", "train-classifier", str(rendered), "--out", str(out), "--image", "agentview_image",
            "--size", "32", "--frames", "2", "--width", "8", "--epochs", "10", "--shift", "2", "--holdout", "0.5"]
    res = runner.invoke(app, [*args, "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout.strip().splitlines()[-1])
    assert doc["image"]["n_test"] == doc["lowdim"]["n_test"] == 4 and len(doc["test"]) == 4
    assert sum(row["n"] for row in doc["by_kind"].values()) == 4
    clf = load_classifier(out)
    assert isinstance(clf, ImageSuccessClassifier) and clf.report is not None
    assert clf.report.as_dict() == doc["image"]
    table = runner.invoke(app, args)
    assert table.exit_code == 0 and "low-dim" in table.stdout and "held-out kind" in table.stdout
    bad = runner.invoke(app, ["quality", "train-classifier", str(rendered), "--out", str(out), "--image", "agentview"])
    assert_cli_error(bad, 1, "agentview", "_image")
    copy = tmp_path / "rendered.hdf5"
    shutil.copy(rendered, copy)
    ran = runner.invoke(app, ["quality", "run", str(copy), "--classifier", str(out), "--max-rejected", "1", "--json"])
    assert ran.exit_code == 0, ran.output  # `quality run` loads the image classifier file
    res = runner.invoke(app, ["quality", "run", str(rendered), "--classifier", str(tmp_path / "nope.safetensors")])
    assert_cli_error(res, 2, "nope.safetensors")


def test_the_split_keeps_rare_kinds_on_both_sides():
    def ep(kind: str) -> LabelledEpisode:
        return LabelledEpisode("f.hdf5", kind, float(kind == "success"), kind, {}, {})

    eps = [ep("success")] * 10 + [ep("never_lifted")] * 8 + [ep("on_peg")] * 2 + [ep("other")]
    s = strata(eps)
    assert list(s[-3:]) == ["on_peg", "on_peg", "never_lifted"]  # the lone "other" joins the commonest failures
    tr, te = holdout_split(s, 0.3, 0)
    assert {s[i] for i in te} >= {"on_peg", "success"} and {s[i] for i in tr} >= {"on_peg", "success"}
    assert set(strata([ep("success")] * 4 + [ep("never_lifted")] * 3 + [ep("other")])) == {"success", "never_lifted"}
    assert set(strata([ep("success")] * 4 + [ep("other")])) == {"success", "failure"}  # the labels
