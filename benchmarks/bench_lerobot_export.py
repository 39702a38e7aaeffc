"""LeRobot export speed: ``export_lerobot`` (pyarrow, direct) vs LeRobot 0.4.4's own writer.

Synthesises a Square-shaped robomimic file (RobomimicWriter, random data: the Square obs keys,
states 45, actions 7, executed_actions 7, masks), then times on the same data:

* DQ: ``export_lerobot(file, out)`` (warm process; best and median of the rounds; every round
  checks the file anew, as the first export in a process does), and the import back;
* LeRobot: ``LeRobotDataset.create`` + ``add_frame`` per frame + ``save_episode`` + ``finalize``
  in the isolated LeRobot environment (tools/lerobot_env.sh), by subprocess, same features.

    .venv/bin/python benchmarks/bench_lerobot_export.py                 # 300 demos x ~250 steps
    .venv/bin/python benchmarks/bench_lerobot_export.py --demos 20 --no-lerobot
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import json
import shutil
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

from dq_datasets.hdf5 import structure  # noqa: E402
from dq_datasets.lerobot import export_lerobot, import_lerobot  # noqa: E402
from dq_datasets.lerobot.testing import synth_square  # noqa: E402

def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=int, default=300)
    ap.add_argument("--steps", type=int, default=250)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-lerobot", action="store_true", help="skip LeRobot's writer (no isolated env needed)")
    ap.add_argument("--workdir", type=Path, default=None, help="keep files here instead of a temp folder")
    args = ap.parse_args()
    work = args.workdir or Path(tempfile.mkdtemp(prefix="bench_lerobot_"))
    work.mkdir(parents=True, exist_ok=True)
    src = work / "square_synth.hdf5"
    src.unlink(missing_ok=True)
    t0 = time.perf_counter()
    frames = synth_square(src, args.demos, args.steps, jitter=0.2)
    print(f"machine: {machine()}")
    print(f"source: {args.demos} demos, {frames} frames, {src.stat().st_size / 1e6:.0f} MB (synthesised in {time.perf_counter() - t0:.1f} s)")

    warm = work / "warm.hdf5"
    warm.unlink(missing_ok=True)
    synth_square(warm, 2, 10)
    shutil.rmtree(work / "warm_out", ignore_errors=True)
    export_lerobot(warm, work / "warm_out")  # imports (pyarrow, pandas) out of the timings
    out = work / "dq_out"

    cpus: list[float] = []

    def dq_rounds(n: int) -> list[float]:
        times = []
        for _ in range(n):
            shutil.rmtree(out, ignore_errors=True)
            structure._SHARED.clear()  # no demo verdicts kept from the round before
            t, c = time.perf_counter(), time.process_time()
            export_lerobot(src, out)
            times.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
        return times

    times = dq_rounds(args.rounds)
    lr: dict = {}
    if not args.no_lerobot:  # LeRobot's run sits between two sets of DQ rounds (this machine is shared and noisy)
        import lerobot_driver as drv

        t = time.perf_counter()
        python = drv.lerobot_python()
        print(f"LeRobot env ready in {time.perf_counter() - t:.1f} s ({python.parent.parent.name})")
        npz = work / "lerobot_input.npz"
        drv.write_input(src, npz)
        shutil.rmtree(work / "lerobot_out", ignore_errors=True)
        lr = drv.lerobot_write(python, work / "lerobot_out", npz, dtype="float64")
        if not lr.get("ok"):
            raise SystemExit(f"LeRobot writer failed: {lr}")
        times += dq_rounds(args.rounds)
    best, median = min(times), float(np.median(times))
    back = work / "back.hdf5"
    back.unlink(missing_ok=True)
    t = time.perf_counter()
    import_lerobot(out, back)
    import_s = time.perf_counter() - t
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1e6
    result = {"frames": frames, "demos": args.demos, "dq_export_s": best, "dq_export_median_s": median, "dq_export_s_all": times,
              "dq_export_cpu_s_min": min(cpus), "dq_export_cpu_s_median": float(np.median(cpus)),
              "dq_frames_per_s": frames / best, "dq_import_s": import_s, "dq_out_mb": size}
    print(f"DQ export:  best {best:.2f} s, median {median:.2f} s of {len(times)} ({', '.join(f'{x:.2f}' for x in times)}) "
          f"= {frames / best:,.0f} frames/s (median {frames / median:,.0f}), {size:.0f} MB on disk; import back {import_s:.2f} s")
    if lr:
        result.update({"lerobot_s": lr["seconds"], "lerobot_cpu_s": lr["cpu_seconds"], "lerobot_frames_per_s": lr["frames_per_s"],
                       "speedup_cpu_median": lr["cpu_seconds"] / float(np.median(cpus)),
                       "speedup": (frames / best) / lr["frames_per_s"], "speedup_median": (frames / median) / lr["frames_per_s"]})
        print(f"LeRobot 0.4.4 writer (add_frame/save_episode/finalize): {lr['seconds']:.1f} s = {lr['frames_per_s']:,.0f} frames/s")
        print(f"speed-up: {result['speedup']:.0f}x best, {result['speedup_median']:.0f}x median wall; "
              f"{result['speedup_cpu_median']:.0f}x in CPU time (LeRobot {lr['cpu_seconds']:.1f} s / DQ median {np.median(cpus):.2f} s) "
              f"(target >= 50x)")
    print(json.dumps(result))
    if args.workdir is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
