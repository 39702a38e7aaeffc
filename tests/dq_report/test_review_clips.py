"""Review clips on real frames: the report of an unlabelled rendered square-ph set embeds one
animated WebP per queued episode, `dq review` says where each is, a low-dim report has none."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from dq_cli.main import app
from dq_quality.clips import FPS, MAX_FRAMES, MIN_WIDTH, clip_steps, write_clips
from dq_quality.presets import load_sim_preset
from dq_quality.review import media_path
from dq_report import ReportOptions, build_report, write_report
from dq_report.build import MEDIA_DIR

STRIP_H = 72
runner = CliRunner()


def _unlabel(path) -> dict[str, int]:
    """Drop the success labels (as a real teleoperation log has none): gate 4 queues every demo.
    Returns each demo's step count."""
    f: Any = h5py.File(path, "r+")  # untyped: h5py's items are a union of groups, datasets and types
    with f:
        for d in f["data"]:
            g = f["data"][d]
            del g["successes"]
            del g.attrs["success"]
        return {d: int(f["data"][d].attrs["num_samples"]) for d in f["data"]}


@pytest.fixture(scope="module")
def unlabelled(rendered_set, tmp_path_factory):
    p = tmp_path_factory.mktemp("clips") / "ph_frames.hdf5"
    shutil.copy(rendered_set, p)
    p.chmod(0o644)
    return p, _unlabel(p)


@pytest.fixture(scope="module")
def report(unlabelled, tmp_path_factory):
    path, _ = unlabelled
    out = tmp_path_factory.mktemp("report")
    rep = build_report(path, ReportOptions(load_sim_preset("bc")), out)
    write_report(rep, out)
    return rep, out


def _decode(path) -> tuple[int, tuple[int, int], list[int]]:
    with Image.open(path) as im:
        assert im.format == "WEBP" and getattr(im, "is_animated", False)
        durations = []
        n = int(getattr(im, "n_frames", 1))
        for i in range(n):
            im.seek(i)
            im.load()  # the frame's duration is known once it is decoded
            durations.append(im.info["duration"])
        return n, im.size, durations


def test_the_report_embeds_a_clip_of_each_queued_episode(report, unlabelled):
    rep, out = report
    _, steps = unlabelled
    queue = rep.data["review_queue"]
    assert [q["demo"] for q in queue] == sorted(steps) and rep.data["counts"]["review"] == len(steps)
    html = (out / "report.html").read_text()
    saved = json.loads((out / "report.json").read_text())
    for q, kept in zip(queue, saved["review_queue"]):
        demo = q["demo"]
        assert q["clip"] == kept["clip"] == f"{MEDIA_DIR}/{demo}.webp"
        clip = out / q["clip"]
        n, size, durations = _decode(clip)
        assert n == len(clip_steps(steps[demo])) and n <= MAX_FRAMES
        assert size == (MIN_WIDTH, MIN_WIDTH + STRIP_H)  # 32 px frames enlarged 5x, the strip below
        assert set(durations) == {round(1000 / FPS)}
        assert clip.stat().st_size < 200_000
        assert f'src="{MEDIA_DIR}/{demo}.webp"' in html and f'id="clip-{demo}"' in html
    assert sorted(p.name for p in (out / MEDIA_DIR).iterdir()) == [f"{d}.webp" for d in sorted(steps)]


def test_the_clip_shows_the_frames_and_marks_a_finding_step(rendered_set, tmp_path):
    plain = write_clips(rendered_set, {"demo_1": []}, tmp_path / "a")
    marked = write_clips(rendered_set, {"demo_1": [{"gate": "schema", "rule": "frozen_frames", "step": 40}]}, tmp_path / "b")
    (c,) = plain
    assert c.keys == ("agentview_image",) and c.path.parent == tmp_path / "a"
    with h5py.File(rendered_set, "r") as f:
        first = np.asarray(f["data/demo_1/obs/agentview_image"][0])  # pyright: ignore[reportIndexIssue]
    with Image.open(c.path) as a, Image.open(marked[0].path) as b:
        fa, fb = np.asarray(a.convert("RGB")), np.asarray(b.convert("RGB"))
    top = fa[:MIN_WIDTH, :MIN_WIDTH].reshape(32, 5, 32, 5, 3)[:, 2, :, 2].astype(int)
    assert np.abs(top - first).mean() < 8  # the demo's first frame, enlarged (lossy WebP)
    assert np.abs(fa[MIN_WIDTH:].astype(int) - fb[MIN_WIDTH:]).max() > 100  # the finding's red line and label
    assert np.abs(fa[:MIN_WIDTH].astype(int) - fb[:MIN_WIDTH]).mean() < 2  # the frames alike


def test_dq_review_prints_where_to_watch_each_queued_episode(unlabelled, tmp_path):
    src, steps = unlabelled
    p = tmp_path / src.name
    shutil.copy(src, p)
    res = runner.invoke(app, ["quality", "run", str(p), "--sim"])
    assert res.exit_code in (0, 1), res.output
    res = runner.invoke(app, ["review", str(p)])
    assert res.exit_code == 0, res.output
    media = media_path(p)
    for demo, n in steps.items():
        clip = media / f"{demo}.webp"
        assert f"watch {demo}: {clip}" in res.output
        assert _decode(clip)[0] == len(clip_steps(n))


def test_a_low_dim_report_has_no_clips(unlabelled_set, tmp_path):
    rep = build_report(unlabelled_set, ReportOptions(load_sim_preset("bc")), tmp_path)
    write_report(rep, tmp_path)
    assert rep.data["review_queue"] and all("clip" not in q for q in rep.data["review_queue"])
    assert not (tmp_path / MEDIA_DIR).exists() and "<figure id=\"clip-" not in (tmp_path / "report.html").read_text()


def test_headless_chromium_decodes_the_clips_beside_the_page(report, tmp_path):
    chromium = Path("/usr/bin/chromium")
    if os.environ.get("DQ_SKIP_CHROMIUM") == "1":
        pytest.skip("DQ_SKIP_CHROMIUM=1")
    if not chromium.exists():
        pytest.fail("headless Chromium missing: `make chromium` installs Debian's package (apt-get install -y chromium)")
    rep, out = report
    js = ('<script>addEventListener("load",()=>{const i=[...document.images].filter(x=>'
          'x.src.endsWith(".webp"));const b=i.filter(x=>!(x.complete&&x.naturalWidth>0));'
          'document.body.setAttribute("data-dq-check",i.length+":"+b.length)});</script>')
    probe = out / "probe.html"  # beside the page, so the clips' relative paths resolve as the page's do
    probe.write_text((out / "report.html").read_text().replace("</body>", js + "</body>"))
    run = subprocess.run([str(chromium), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                          f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom",
                          probe.as_uri()], check=False, capture_output=True, text=True, timeout=120)
    probe.unlink()
    assert f'data-dq-check="{len(rep.data["review_queue"])}:0"' in run.stdout, run.stdout[-500:]
