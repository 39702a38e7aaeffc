"""The commands on a LeRobot v3.0 folder written by DQ's export give the verdicts and figures they
give on the robomimic file it came from (a real collected square-mh), and leave the folder as it was."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from dq_cli.main import app
from dq_datasets.lerobot import export_lerobot
from dq_datasets.filter_key_lists import LISTS_SCHEMA, lists_path
from dq_datasets.lerobot.reader import folder_identity
from dq_datasets.protocol import open_reader

runner = CliRunner()


@pytest.fixture
def pair(collected_mh, tmp_path: Path) -> tuple[Path, Path]:
    """A writable copy of the collected file and its LeRobot export."""
    src, _ = collected_mh
    h5 = tmp_path / "mh.hdf5"
    shutil.copy(src, h5)
    os.chmod(h5, 0o644)
    export_lerobot(h5, tmp_path / "mh_lr")
    return h5, tmp_path / "mh_lr"


def _ok(args: list[str]) -> str:
    out = runner.invoke(app, args)
    assert out.exit_code == 0, out.output
    return out.output


def _quality(path: Path) -> dict:
    return json.loads(_ok(["quality", "run", str(path), "--json", "--max-rejected", "1.0"]))


def test_info_and_metrics_agree(pair) -> None:
    h5, lr = pair
    info_h5, info_lr = _ok(["info", str(h5)]), _ok(["info", str(lr)])
    body = lambda text: " ".join(text.split()).split(":", 1)[1]  # noqa: E731 - after the path
    assert "demos" in info_lr and body(info_lr) == body(info_h5)
    m_h5, m_lr = (json.loads(_ok(["metrics", str(p), "--json"])) for p in (h5, lr))
    assert m_lr["episodes"] == m_h5["episodes"] > 0
    assert m_lr["dataset"] == m_h5["dataset"] and m_lr["per_episode"] == m_h5["per_episode"]


def test_quality_run_same_verdicts_and_keys_beside_the_folder(pair) -> None:
    h5, lr = pair
    before = folder_identity(lr)
    q_h5, q_lr = _quality(h5), _quality(lr)
    for part in ("counts", "gates", "rules", "dataset_checks", "episodes", "corrupt"):
        assert q_lr[part] == q_h5[part], part
    assert sum(q_lr["counts"].values()) == len(q_lr["episodes"]) > 0
    assert folder_identity(lr) == before  # the source folder is not modified
    side = json.loads(lists_path(lr).read_text())
    assert side["schema"] == LISTS_SCHEMA and side["dataset"] == lr.name
    with open_reader(h5) as a, open_reader(lr) as b:
        for key in ("dq_accepted", "dq_review", "dq_rejected"):
            assert b.mask(key) == a.mask(key)
            assert side["filter_keys"][key]["demos"] == a.mask(key)
            assert side["filter_keys"][key]["episodes"] == [b.episode_index(d) for d in a.mask(key)]  # type: ignore[attr-defined]
        assert set(b.filter_keys()) <= set(a.filter_keys())


def test_review_decisions_agree(pair) -> None:
    h5, lr = pair
    q = _quality(h5)
    assert _quality(lr)["episodes"] == q["episodes"]
    first, second = (e["demo"] for e in q["episodes"][:2])
    from dq_quality import review as rv

    assert rv.queue(lr) == rv.queue(h5)
    for p in (h5, lr):
        _ok(["review", str(p), "--accept", first, "--reject", second, "--who", "ana", "--note", "x"])
    assert rv.decisions(lr) == rv.decisions(h5) == {first: "accept", second: "reject"}
    assert [e["demo"] for e in rv.read_audit_log(lr)] == [first, second]
    again_h5, again_lr = _quality(h5), _quality(lr)
    assert again_lr["episodes"] == again_h5["episodes"]
    status = {e["demo"]: (e["status"], e["decided_by"]) for e in again_lr["episodes"]}
    assert status[first] == ("accepted", "review") and status[second] == ("rejected", "review")
    with open_reader(lr) as r:
        assert first in r.mask("dq_accepted") and second in r.mask("dq_rejected")


def test_report_same_figures_and_numbers(pair, tmp_path: Path) -> None:
    import io

    import numpy as np
    from PIL import Image

    from dq_cli.report import make_report

    h5, lr = pair
    (a, _), (b, _) = (make_report(p, tmp_path / f"rep_{p.name}") for p in (h5, lr))
    assert b.data["episodes"] == a.data["episodes"] > 0
    for part in ("counts", "gates", "verdicts", "per_episode", "dataset_metrics", "operators", "subset_coverage", "advice"):
        assert b.data[part] == a.data[part], part
    assert set(b.figures) == set(a.figures) and b.figures
    pixels = lambda png: np.asarray(Image.open(io.BytesIO(png)))  # noqa: E731
    for name in a.figures:
        assert np.array_equal(pixels(b.figures[name]), pixels(a.figures[name])), name
    assert not lists_path(lr).exists()  # the report only reads
