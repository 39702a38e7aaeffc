"""``dq report``: report.json (versioned schema) and report.html, checked in headless Chromium."""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run"]


def _dq(args, env, **kw):
    return subprocess.run([sys.executable, "-m", "dq_cli.main", *map(str, args)], check=False, capture_output=True, text=True,
                          env=env, timeout=600, **kw)


@pytest.fixture(scope="module")
def built(recorded_set, tmp_path_factory, subprocess_env):
    d = tmp_path_factory.mktemp("report")
    data = d / "set.hdf5"
    shutil.copy(recorded_set, data)
    thr = d / "sim.toml"  # sim-scale marks (what `dq quality calibrate` derives from the PH-like set)
    thr.write_text('extends = "diffusion"\nmax_rms_jerk = 45.0\nmax_speed_cv = 0.85\njoint_limit_margin_rad = -0.015\n')
    out = _dq(["report", data, "--out", d / "out", "--thresholds", thr, "--dtw", "--max-rejected", "1.0"], subprocess_env)
    assert out.returncode == 0, out.stdout + out.stderr
    return data, d / "out", out


def test_report_json_has_every_part(built, recorded_set):
    data, out, proc = built
    rep = json.loads((out / "report.json").read_text())
    assert rep["schema"] == "dq-report/1" and rep["episodes"] == 8 and rep["thresholds"]["algorithm"] == "diffusion"
    assert set(rep["gates"]) == {"schema", "kinematic", "smoothness", "success"}
    assert sum(rep["counts"].values()) == 8 and len(rep["verdicts"]) == 8 and len(rep["per_episode"]) == 8
    ep = next(iter(rep["per_episode"].values()))
    assert {"rms_jerk", "eef_speed_cv", "smooth_action", "joint_speed_frac_max", "dq_status"} <= set(ep)
    dm = rep["dataset_metrics"]
    assert dm["state_coverage"]["pairwise_distance"] > 0 and dm["lengths"]["cv"] > 0 and dm["starts"] is not None
    assert rep["dtw"]["within_mean"] > 0 and rep["operators"][0]["dtw_within"] is not None
    assert rep["subset_coverage"][0]["name"] == "all"
    assert any("the curation study" in a["finding"] for a in rep["advice"])
    assert {"gate_funnel", "length_histogram", "start_heatmap", "workspace", "dtw_matrix", "grasp_orientations",
            "subset_coverage", "joints_robot0"} <= set(rep["figures"]) and rep["figures_skipped"] == {}
    assert rep["robot"]["name"] == "Panda" and rep["joint_figures"]["joints_robot0"]["panels"][:7] == [
        f"joint{i}" for i in range(1, 8)]
    assert str(out / "report.html") in proc.stdout
    from dq_datasets.hdf5 import RobomimicReader

    with RobomimicReader(data) as r, RobomimicReader(recorded_set) as orig:  # the report only reads
        assert r.filter_keys() == orig.filter_keys()


def test_every_embedded_image_decodes_and_nothing_is_fetched(built):
    html = (built[1] / "report.html").read_text()
    assert not re.search(r"""(src|href)=["'](https?:|//)""", html)
    imgs = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    assert len(imgs) == 8  # the seven figures of the article's metrics and the arm's joint positions
    for b64 in imgs:
        im = Image.open(io.BytesIO(base64.b64decode(b64)))
        im.load()
        assert im.size[0] > 100 and im.size[1] > 100


def test_exit_codes(built, tmp_path, subprocess_env, assert_cli_error):
    data, _, _ = built
    strict = _dq(["report", data, "--out", tmp_path / "o", "--max-rejected", "0.0"], subprocess_env)
    assert strict.returncode == 1, strict.stderr  # the real failed attempts are rejected
    junk = tmp_path / "junk.hdf5"
    junk.write_text("not hdf5")
    bad = _dq(["report", junk, "--out", tmp_path / "o2"], subprocess_env)
    assert_cli_error(bad, 2, "junk.hdf5")


@pytest.fixture(scope="module")
def chromium():
    if os.environ.get("DQ_SKIP_CHROMIUM") == "1":
        pytest.skip("DQ_SKIP_CHROMIUM=1")
    if not CHROMIUM.exists():
        pytest.fail("headless Chromium missing: `make chromium` installs Debian's package (apt-get install -y chromium)")
    return CHROMIUM


def _browser(args, tmp_path, url):
    profile = tmp_path / f"profile{len(list(tmp_path.iterdir()))}"
    return subprocess.run([str(CHROMIUM), *FLAGS, f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
                           *args, url], check=False, capture_output=True, text=True, timeout=120)


def test_page_in_headless_chromium(built, chromium, tmp_path):
    html = built[1] / "report.html"
    shot = tmp_path / "shot.png"
    run = _browser([f"--screenshot={shot}", "--window-size=1200,3000"], tmp_path, html.as_uri())
    assert shot.exists(), run.stderr[-2000:]
    console = [ln for ln in run.stderr.splitlines() if "CONSOLE" in ln]
    assert console == []  # the page has no scripts: any console line is an error
    px = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert px.std() > 10 and (px < 128).mean() > 0.005  # text and plots drawn, not a blank page
    # the browser decodes every plot: a copy of the page reports naturalWidth of each image
    probe = tmp_path / "probe.html"
    js = ('<script>addEventListener("load",()=>{const i=[...document.images];const b=i.filter(x=>!(x.complete&&'
          'x.naturalWidth>0));document.body.setAttribute("data-dq-check",i.length+":"+b.length)});</script>')
    probe.write_text(html.read_text().replace("</body>", js + "</body>"))
    dom = _browser(["--virtual-time-budget=5000", "--dump-dom"], tmp_path, probe.as_uri())
    assert 'data-dq-check="8:0"' in dom.stdout, dom.stdout[-500:]


def test_grasp_figure_takes_quaternions_whose_norm_under_or_overflows():
    # scipy's from_quat refuses norms it cannot normalise (a fuzz case reached it untyped)
    import numpy as np

    from dq_report.figures import grasp_orientations

    q = np.array([[1e-200, 0, 0, 1e-200], [1e300, 1e300, 0, 0], [0, 0, 0, 1.0], [np.nan, 0, 0, 1], [0, 0, 0, 0]])
    assert grasp_orientations(q)[:8] == b"\x89PNG\r\n\x1a\n"
