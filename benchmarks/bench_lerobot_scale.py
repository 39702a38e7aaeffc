"""DQ's metrics and quality gates on a large LeRobot set, beside lerobot-doctor on the same folder.

    .venv/bin/python benchmarks/bench_lerobot_scale.py --work DIR [--episodes 1000] [--length 300]
        [--doctor PATH] [--out FILE]

Writes (once, kept in ``DIR``) an SO-101 set of ``--episodes`` episodes x ``--length`` frames at
30 fps with LeRobot 0.4.4's own writer (the side environment, ``tools/lerobot_env.sh``): smooth
joint paths in RANGE_M100_100 units with a little sensor noise, ``so101_follower``, ``<joint>.pos``
names. Also writes the first quarter and half of it as folders of their own, so peak memory can be
read against the number of episodes. Then, for each folder, runs as child processes (one at a time,
each timed by wall clock and measured by its own peak resident memory from ``wait4``):

* ``dq metrics FOLDER --json`` (the per-episode table and the dataset metrics);
* ``dq quality run FOLDER --json`` (the four gates);
* with ``--doctor``, ``lerobot-doctor check FOLDER --json`` (its 11 checks), the tool a LeRobot
  user runs instead.

Prints frames/s of each, DQ's ratio against lerobot-doctor in the same run, the marginal rate and
memory between the smallest and the largest set (what each further frame costs, process start-up
cancelled), the verdicts with the rules that decided them, and the load.
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy loads with)
import argparse
import json
import os
import resource
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from benchmarks._common import ResultsLog  # noqa: E402

FPS = 30
JOINTS = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")


def episodes(n: int, length: int, seed: int) -> np.ndarray:
    """``n`` episodes of ``length`` frames: per joint a sum of two slow sines (random amplitude and
    phase, inside +-80) plus 0.05-unit noise; the gripper opens and closes once."""
    rng = np.random.default_rng(seed)
    t = np.arange(length) / FPS
    out = np.empty((n, length, len(JOINTS)), dtype=np.float32)
    for e in range(n):
        amp = rng.uniform(10, 40, (2, 5))
        freq = rng.uniform(0.05, 0.3, (2, 5))
        phase = rng.uniform(0, 2 * np.pi, (2, 5))
        body = (amp[:, None, :] * np.sin(2 * np.pi * freq[:, None, :] * t[None, :, None] + phase[:, None, :])).sum(0)
        out[e, :, :5] = np.clip(body, -80, 80) + rng.normal(0, 0.05, (length, 5))
        g = np.where((t > t[-1] * 0.3) & (t < t[-1] * 0.7), 10.0, 80.0)
        out[e, :, 5] = g + rng.normal(0, 0.05, length)
    return out


def write_set(python: Path, root: Path, eps: np.ndarray, tmp: Path) -> dict:
    import lerobot_driver as drv

    names = np.array([f"{j}.pos" for j in JOINTS])
    act = eps.reshape(-1, eps.shape[2])
    lengths = np.full(len(eps), eps.shape[1])
    done = np.concatenate([np.arange(n) == n - 1 for n in lengths])
    npz = tmp / f"{root.name}.npz"
    np.savez(npz, lengths=lengths, fps=FPS, task="pick the cube", robot_type="so101_follower", action=act,
             action_names=names, state=act, state_names=names, reward=np.zeros(len(act)), done=done)
    out = drv.lerobot_write(python, root, npz, dtype="float32", timeout_s=3600)
    npz.unlink()
    if not out.get("ok"):
        raise SystemExit(f"LeRobot's writer failed: {out.get('error')}")
    return out


def run_child(cmd: list[str]) -> tuple[float, float, int, str]:
    """(wall seconds, peak RSS MiB, exit code, last stdout) of one child process."""
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    out_b = p.stdout.read() if p.stdout else b""
    err_b = p.stderr.read() if p.stderr else b""
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    text = out_b.decode(errors="replace") or err_b.decode(errors="replace")
    return wall, ru.ru_maxrss / 1024.0, p.returncode, text


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, required=True, help="where the generated folders are written and kept")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--length", type=int, default=300)
    ap.add_argument("--doctor", help="the lerobot-doctor executable (its own venv)")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    extra = ""
    if a.doctor:
        extra = subprocess.run([a.doctor, "--version"], capture_output=True, text=True).stdout.strip()
    log = ResultsLog(Path(__file__).name, extra)
    a.work.mkdir(parents=True, exist_ok=True)
    import lerobot_driver as drv

    python = drv.lerobot_python()
    sizes = [a.episodes // 4, a.episodes // 2, a.episodes]
    eps = episodes(a.episodes, a.length, seed=0)
    folders = []
    for n in sizes:
        root = a.work / f"so101_{n}x{a.length}"
        if not (root / "meta" / "info.json").is_file():
            w = write_set(python, root, eps[:n], a.work)
            log.say(f"wrote {root.name} with LeRobot's writer: {w['frames']} frames in {w['seconds']:.1f} s")
        folders.append((n, root))
    dq = [sys.executable, "-m", "dq_cli.main"]
    timings: dict[str, list[tuple[int, float, float]]] = {}
    for n, root in folders:
        frames = n * a.length
        log.say(f"=== {root.name}: {n} episodes, {frames} frames; load {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        runs = {"dq metrics": dq + ["metrics", str(root), "--json"],
                "dq quality run": dq + ["quality", "run", str(root), "--json", "--max-rejected", "1.0"]}
        if a.doctor:
            runs["lerobot-doctor"] = [a.doctor, "check", str(root), "--json"]
        walls = {}
        for name, cmd in runs.items():
            wall, rss, rc, text = run_child(cmd)
            walls[name] = wall
            ok = "ok" if rc == 0 or name == "lerobot-doctor" else f"FAILED: {text.strip()[-300:]}"
            log.say(f"  {name}: {wall:.2f} s, {frames / wall:,.0f} frames/s, peak RSS {rss:.0f} MiB, exit {rc} ({ok})")
            timings.setdefault(name, []).append((frames, wall, rss))
            if name == "dq quality run" and rc == 0:
                try:
                    q = json.loads(text)
                    rules = Counter(f"{f['gate']}.{f['rule']}" for e in q["episodes"] for f in e["findings"])
                    log.say(f"    verdicts {q['counts']}; findings {dict(rules.most_common())}")
                except (ValueError, KeyError):
                    pass
        if a.doctor:
            for name in ("dq metrics", "dq quality run"):
                log.say(f"  {name} / lerobot-doctor wall time: {walls[name] / walls['lerobot-doctor']:.3f}")
    log.say("marginal cost, largest set against the smallest (the start-up of each process cancels):")
    for name, rows in timings.items():
        (f0, w0, m0), (f1, w1, m1) = rows[0], rows[-1]
        log.say(f"  {name}: {(f1 - f0) / max(w1 - w0, 1e-9):,.0f} frames/s; peak RSS {m1 - m0:+.0f} MiB for "
                f"{f1 - f0:,} more frames; start-up and fixed cost about {w0 - f0 * (w1 - w0) / max(f1 - f0, 1):.2f} s")
    log.say(f"self peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB; "
            f"load at end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    log.write(a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
