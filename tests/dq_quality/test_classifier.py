"""Gate 4's success classifier on real recorded episodes (successes and real failed attempts)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from dq_datasets.hdf5 import RobomimicReader
from dq_errors import InvalidArgument, UnreadableInput
from dq_quality import PipelineOptions, load_preset, run_pipeline
from dq_quality.classifier import (
    LowDimSuccessClassifier,
    SuccessClassifier,
    lowdim_features,
    train_classifier,
)
from dq_quality.pipeline import labelled_features


@pytest.fixture(scope="module")
def pairs(recorded_set):
    return labelled_features(recorded_set, load_preset("bc"), lowdim_features)


def test_trained_classifier_reports_held_out_metrics(pairs):
    labels = [lab for _, lab in pairs]
    assert 0 < sum(labels) < len(labels)
    clf = train_classifier(pairs, holdout=0.5, seed=0)
    rep = clf.report
    assert rep is not None and rep.n_test == len(pairs) // 2 and rep.n_train + rep.n_test == len(pairs)
    assert 0 <= rep.precision <= 1 and 0 <= rep.recall <= 1
    assert rep.accuracy >= 0.75, rep  # final nut pose vs the learnt goal separates these well
    assert isinstance(clf, SuccessClassifier)


def test_saved_model_is_json_and_predicts_the_same(pairs, tmp_path):
    clf = train_classifier(pairs, holdout=0.5, seed=1)
    p = clf.save(tmp_path / "m.json")
    back = LowDimSuccessClassifier.load(p)
    feats = [f for f, _ in pairs]
    assert np.allclose(back.predict_proba(feats), clf.predict_proba(feats))
    assert back.report == clf.report
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(UnreadableInput):
        LowDimSuccessClassifier.load(tmp_path / "bad.json")


def test_needs_both_classes(pairs):
    with pytest.raises(InvalidArgument, match="failures"):
        train_classifier([(f, 1.0) for f, _ in pairs])


def test_pipeline_uses_the_classifier_without_labels_and_never_rejects_on_it(recorded_set, unlabelled_set, pairs, tmp_path):
    clf = LowDimSuccessClassifier.fit([f for f, _ in pairs], [lab for _, lab in pairs])
    p = tmp_path / "unlabelled.hdf5"
    shutil.copy(unlabelled_set, p)
    t = load_preset("bc").replace(max_rms_jerk=1e9, max_speed_cv=1e9, joint_limit_margin_rad=-1.0,
                                  max_joint_speed_frac=10.0)
    result = run_pipeline(p, PipelineOptions(t, classifier=clf))
    with RobomimicReader(recorded_set) as r:
        truth = {d: bool(r.metadata(d)["success"]) for d in r.demos()}
    for v in result.verdicts:
        assert v.success_source == "classifier" and v.p_success is not None
        assert v.stopped_at != "success"  # the classifier sends to review, never rejects
        if v.status == "accepted":
            assert truth[v.demo] and v.p_success >= 0.5 + t.classifier_margin
        else:
            assert v.status == "review" and any(f.rule == "classifier" for f in v.findings)
    assert any(v.status == "review" for v in result.verdicts)  # the failures are queued
    # without a classifier and without labels, everything is queued for a person
    bare = run_pipeline(p, PipelineOptions(t))
    assert {v.status for v in bare.verdicts} == {"review"}


def test_nut_features_follow_the_files_object_layout():
    # robosuite 1.5 puts the nut's position at object[7:10], robomimic's 1.4 downloads at [0:3]:
    # the features read the columns the file's task descriptor names, never a guessed layout.
    from dq_datasets.schema import EpisodeRecord
    from dq_datasets.tasks import task_descriptor

    obj = np.zeros((4, 14))
    obj[:, 0:3] = [0.1, 0.2, 0.9]   # 1.5: nut-to-eef vector; 1.4: nut position
    obj[:, 7:10] = [0.5, 0.6, 0.8]  # 1.5: nut position; 1.4: nut-to-eef vector
    ep = EpisodeRecord(obs={"object": obj, "robot0_gripper_qpos": np.zeros((4, 2))},
                       actions=np.zeros((4, 7)), rewards=np.zeros(4), dones=np.zeros(4))
    new = lowdim_features(ep, task_descriptor({"env_name": "NutAssemblySquare", "env_version": "1.5.2"}))
    old = lowdim_features(ep, task_descriptor({"env_name": "NutAssemblySquare", "env_version": "1.4.1"}))
    assert (new["nut_x"], new["nut_z"]) == (0.5, 0.8) and (old["nut_x"], old["nut_z"]) == (0.1, 0.9)
    assert new["eef_to_nut"] == pytest.approx(np.linalg.norm([0.1, 0.2, 0.9]))
    assert old["eef_to_nut"] == pytest.approx(np.linalg.norm([0.5, 0.6, 0.8]))
    unknown = lowdim_features(ep)  # no descriptor: NaN, not the 1.5 columns
    assert np.isnan(float(unknown["nut_x"])) and unknown["length"] == 4.0  # type: ignore[arg-type]
