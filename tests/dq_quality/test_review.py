"""The review queue: listing, decisions as filter keys + an append-only audit log, reruns."""

from __future__ import annotations

import subprocess

import pytest

from dq_datasets.hdf5 import RobomimicReader
from dq_errors import InvalidArgument, NotFound
from dq_quality import PipelineOptions, load_preset, run_pipeline
from dq_quality import review as rv


def _lenient(path):
    """Loose sim-scale marks: only the simulator's success label rejects on the recorded set."""
    return load_preset("bc").replace(max_rms_jerk=1e9, max_speed_cv=1e9, joint_limit_margin_rad=-1.0,
                                     max_joint_speed_frac=10.0)


def test_decisions_are_keys_and_log_and_reruns_respect_them(fresh_copy, python_exe, subprocess_env, assert_cli_error):
    t = _lenient(fresh_copy)
    with pytest.raises(NotFound, match="no review queue yet"):
        rv.queue(fresh_copy)
    first = run_pipeline(fresh_copy, PipelineOptions(t))
    rejected = first.names("rejected")  # the real failed attempts (simulator label)
    accepted = first.names("accepted")
    assert rejected and accepted
    entries = rv.decide(fresh_copy, accept=[rejected[0]], reject=[accepted[0]], note="looked at the video", who="ana")
    assert [(e["demo"], e["decision"], e["who"]) for e in entries] == [(rejected[0], "accept", "ana"),
                                                                        (accepted[0], "reject", "ana")]
    with RobomimicReader(fresh_copy) as r:
        assert r.mask(rv.ACCEPTED_KEY) == [rejected[0]] and r.mask(rv.REJECTED_KEY) == [accepted[0]]
        assert rejected[0] in r.mask(rv.PASS_KEY) and accepted[0] not in r.mask(rv.PASS_KEY)
    # the log is append-only: a second decision adds lines, keeps the old ones
    rv.decide(fresh_copy, accept=[accepted[0]], note="second look", who="bo")
    log = rv.read_audit_log(fresh_copy)
    assert [e["who"] for e in log] == ["ana", "ana", "bo"] and log[0]["note"] == "looked at the video"
    assert all(e["time"].endswith("+00:00") for e in log)
    assert rv.decisions(fresh_copy) == {rejected[0]: "accept", accepted[0]: "accept"}
    again = {v.demo: v for v in run_pipeline(fresh_copy, PipelineOptions(t)).verdicts}
    assert again[rejected[0]].status == "accepted" and again[rejected[0]].decided_by == "review"
    assert again[accepted[0]].status == "accepted"
    # CLI: a refused decision (no such demo) exits 1 with one line
    out = subprocess.run([python_exe, "-m", "dq_cli.main", "review", str(fresh_copy), "--accept", "demo_99"],
                         check=False, capture_output=True, text=True, env=subprocess_env, timeout=120)
    assert_cli_error(out, 1, "demo_99")


def test_queue_lists_reasons(unlabelled_set, tmp_path, python_exe, subprocess_env):
    import shutil

    p = tmp_path / "u.hdf5"
    shutil.copy(unlabelled_set, p)
    result = run_pipeline(p, PipelineOptions(_lenient(p)))  # no labels, no classifier: a person must look
    items = rv.queue(p)
    assert [i["demo"] for i in items] == result.names("review") and items
    assert all(r["rule"] == "no_label" and r["gate"] == "success" for i in items for r in i["reasons"])
    out = subprocess.run([python_exe, "-m", "dq_cli.main", "review", str(p)],
                         check=False, capture_output=True, text=True, env=subprocess_env, timeout=120)
    assert out.returncode == 0 and "no_label" in out.stdout and items[0]["demo"] in out.stdout
    rv.decide(p, accept=[items[0]["demo"]], note="ok")
    assert [i["demo"] for i in rv.queue(p)] == [i["demo"] for i in items[1:]]


def test_refusals(fresh_copy):
    run_pipeline(fresh_copy, PipelineOptions(_lenient(fresh_copy)))
    with pytest.raises(InvalidArgument):
        rv.decide(fresh_copy, accept=["demo_0"], reject=["demo_0"])
    with pytest.raises(InvalidArgument):
        rv.decide(fresh_copy)
    assert not rv.audit_log_path(fresh_copy).exists()
