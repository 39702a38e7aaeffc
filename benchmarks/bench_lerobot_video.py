"""LeRobot export with video: ``export_lerobot`` (PyAV, AV1) vs LeRobot 0.4.4's own writer, same frames.

Takes a robomimic file with camera frames (``dq render``'s output), then, in one run:

* DQ: ``export_lerobot(file, out)`` (video features, the default) and, for reference,
  ``images_as="png"``; then the import back, and the pixel error of the decoded frames;
* LeRobot: ``LeRobotDataset.create(use_videos=True)`` + ``add_frame`` per frame +
  ``save_episode`` + ``finalize`` in the isolated LeRobot environment (tools/lerobot_env.sh),
  by subprocess, on the same frames and low-dim features (its own timing, imports left out).

Frames per second count dataset frames (one camera frame each per camera). Size per frame is
the MP4 bytes of a camera over its frames, against the raw uint8 ``H*W*3`` bytes.

    .venv/bin/dq collect --preset square-ph --episodes-per-operator 4 --out ph.hdf5
    .venv/bin/dq render ph.hdf5 --cameras agentview --size 84 --out ph84.hdf5
    .venv/bin/python benchmarks/bench_lerobot_video.py ph84.hdf5
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tools"))

from _common import machine  # noqa: E402

from dq_datasets.hdf5 import RobomimicReader  # noqa: E402
from dq_datasets.lerobot import export_lerobot, import_lerobot  # noqa: E402


def _mp4_bytes(root: Path) -> dict[str, int]:
    return {p.name: sum(f.stat().st_size for f in p.rglob("*.mp4")) for p in sorted((root / "videos").iterdir())}


def _timed(fn) -> tuple[float, float]:
    t, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t, time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("source", type=Path, help="robomimic HDF5 file with camera frames (dq render's output)")
    ap.add_argument("--no-lerobot", action="store_true", help="skip LeRobot's writer (no isolated env needed)")
    args = ap.parse_args()
    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1's per-file banner off (both writers)
    work = Path(tempfile.mkdtemp(prefix="bench_lerobot_video_"))
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    print(f"command: benchmarks/bench_lerobot_video.py {args.source.name}{' --no-lerobot' if args.no_lerobot else ''}")
    print(f"revision: {rev}; machine: {machine()}; load (1/5/15 min): {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with RobomimicReader(args.source) as r:
        demos = r.demos()
        frames = sum(r.num_samples(d) for d in demos)
        cams = [k for k in r.obs_keys(demos[0]) if k.endswith("_image")]
        shape = r.shape(demos[0], f"obs/{cams[0]}")[1:]
    raw = int(np.prod(shape))
    print(f"source: {len(demos)} demos, {frames} frames, cameras {cams} at {shape[0]}x{shape[1]} ({raw} raw bytes a frame)")

    export_lerobot(args.source, work / "warm", demos[:1])  # imports (pyarrow, av) out of the timings
    dq_s, dq_cpu = _timed(lambda: export_lerobot(args.source, work / "dq"))
    png_s, _ = _timed(lambda: export_lerobot(args.source, work / "png", images_as="png"))
    imp_s, _ = _timed(lambda: import_lerobot(work / "dq", work / "back.hdf5"))
    sizes = _mp4_bytes(work / "dq")
    png_mb = sum(p.stat().st_size for p in (work / "png/data").rglob("*.parquet")) / 1e6
    errs, sq = [], []
    with RobomimicReader(args.source) as a, RobomimicReader(work / "back.hdf5") as b:
        for d in demos:
            for k in cams:
                e = b.array(d, f"obs/{k}").astype(np.int64) - a.array(d, f"obs/{k}").astype(np.int64)
                errs.append(np.abs(e).reshape(-1))
                sq.append(float(np.mean(e.astype(np.float64) ** 2)) * e.size)
    err = np.concatenate(errs)
    psnr = 10 * np.log10(255.0**2 / (sum(sq) / err.size))
    result = {"frames": frames, "demos": len(demos), "cameras": len(cams), "height": shape[0], "width": shape[1],
              "dq_video_export_s": dq_s, "dq_video_export_cpu_s": dq_cpu, "dq_frames_per_s": frames / dq_s,
              "dq_png_export_s": png_s, "dq_import_s": imp_s,
              "dq_mp4_bytes_per_frame": {k: v / frames for k, v in sizes.items()}, "raw_bytes_per_frame": raw,
              "png_parquet_mb": png_mb, "pixel_mean_abs": float(err.mean()), "pixel_max_abs": int(err.max()),
              "pixel_p99_abs": float(np.percentile(err, 99)), "psnr_db": float(psnr)}
    print(f"DQ export (video): {dq_s:.2f} s ({dq_cpu:.2f} s CPU) = {frames / dq_s:,.0f} frames/s; "
          f"PNG export {png_s:.2f} s; import back (decoding) {imp_s:.2f} s")
    for k, v in sizes.items():
        print(f"  {k}: {v / frames:,.0f} MP4 bytes a frame vs {raw:,} raw = {raw * frames / v:.1f}x smaller")
    print(f"  decoded vs source: mean |error| {err.mean():.2f} levels, p99 {np.percentile(err, 99):.0f}, max {err.max()}, "
          f"PSNR {psnr:.1f} dB; PNG data files {png_mb:.2f} MB")
    if not args.no_lerobot:
        import lerobot_driver as drv

        python = drv.lerobot_python()
        npz = work / "lerobot_input.npz"
        drv.write_input(args.source, npz)
        lr = drv.lerobot_write(python, work / "lerobot_out", npz, dtype="float64", video=True)
        if not lr.get("ok"):
            raise SystemExit(f"LeRobot writer failed: {lr}")
        lr_sizes = _mp4_bytes(work / "lerobot_out")
        result.update({"lerobot_s": lr["seconds"], "lerobot_cpu_s": lr["cpu_seconds"], "lerobot_frames_per_s": lr["frames_per_s"],
                       "lerobot_mp4_bytes_per_frame": {k: v / frames for k, v in lr_sizes.items()},
                       "speedup": (frames / dq_s) / lr["frames_per_s"]})
        print(f"LeRobot 0.4.4 writer (add_frame/save_episode/finalize, video): {lr['seconds']:.2f} s "
              f"({lr['cpu_seconds']:.2f} s CPU) = {lr['frames_per_s']:,.0f} frames/s")
        for k, v in lr_sizes.items():
            print(f"  {k}: {v / frames:,.0f} MP4 bytes a frame")
        print(f"speed-up: {result['speedup']:.1f}x (wall, one run each)")
    print(json.dumps(result))
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
