"""The same seed, the same bytes, under every kernel choice this machine can run; and what pinning costs.

Each command runs in a fresh process whose environment makes a library pick another CPU's
kernels, as that CPU would by default (``OPENBLAS_CORETYPE`` for numpy's and scipy's OpenBLAS,
``NPY_DISABLE_CPU_FEATURES`` for numpy's loops, ``ATEN_CPU_CAPABILITY`` / ``MKL_CBWR`` /
``ONEDNN_MAX_CPU_ISA`` for torch), with 1 and 2 workers. It prints one row per run: the sha256 of
the file written and whether it equals the first run's. Then the same commands pinned and with
``DQ_NUMERICS=native`` (this CPU's own choice) alternate to give the cost of pinning.

    .venv/bin/python benchmarks/bench_determinism.py                       # collect, augment, evaluate
    .venv/bin/python benchmarks/bench_determinism.py --checkpoint run/last.safetensors --out results.txt
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))
from _common import ResultsLog  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import dq_numerics  # noqa: E402

# OpenBLAS core types and the /proc/cpuinfo flags each one's kernels need.
CORETYPES = {"Haswell": {"avx2", "fma"}, "Zen": {"avx2", "fma"}, "SkylakeX": {"avx512f", "avx512bw", "avx512vl"},
             "Cooperlake": {"avx512_bf16"}, "Sandybridge": {"avx"}, "Nehalem": {"sse4_2"}, "Prescott": {"pni"}}
TORCH = {"avx512": {"avx512f", "avx512bw", "avx512vl", "avx512dq"}, "avx2": {"avx2"}, "default": set()}


def _flags() -> set[str]:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("flags"):
            return set(line.partition(":")[2].split())
    return set()


def _run(args: list[str], env: dict[str, str], cwd: Path) -> float:
    """Wall seconds of one ``dq`` process (imports included)."""
    clean = {k: v for k, v in os.environ.items() if k not in dq_numerics.PINNED and k != dq_numerics.OPT_OUT}
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "dq_cli.main", *args], env={**clean, **env}, cwd=cwd,
                         capture_output=True, text=True)
    if res.returncode:
        raise SystemExit(f"dq {' '.join(args)} failed:\n{res.stderr[-3000:]}")
    return time.perf_counter() - t0


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def commands(args: argparse.Namespace, out: Path) -> dict[str, list[str]]:
    cmds = {"collect": ["collect", "--preset", "square-ph", "--episodes-per-operator", str(args.demos), "--out", str(out)],
            "augment": ["augment", "--policy", "scripted:expert", "--sigma", "0.05", "--episodes", str(args.rollouts),
                        "--out", str(out)],
            "evaluate": ["evaluate", "scripted:expert", "--episodes", str(args.rollouts), "--record", str(out)]}
    if args.checkpoint:
        cmds["evaluate checkpoint"] = ["evaluate", str(args.checkpoint.resolve()), "--env", "DQ/Square-v0",
                                       "--episodes", str(args.rollouts), "--horizon", "80", "--record", str(out)]
    return cmds


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").partition("\n")[0])
    p.add_argument("--demos", type=int, default=10, help="square-ph demos per collection")
    p.add_argument("--rollouts", type=int, default=6, help="episodes per augmentation and evaluation")
    p.add_argument("--checkpoint", type=Path, help="also evaluate this policy checkpoint under torch's kernel choices")
    p.add_argument("--cost-rounds", type=int, default=2, help="alternating pinned / native rounds for the cost")
    p.add_argument("--out", type=Path, help="also write the printed results here")
    args = p.parse_args()
    flags = _flags()
    log = ResultsLog("bench_determinism.py")
    say = log.say
    cores = [c for c, need in CORETYPES.items() if need <= flags]
    say(f"OpenBLAS core types this CPU runs: {', '.join(cores)}; skipped: "
        f"{', '.join(c for c in CORETYPES if c not in cores) or 'none'}")
    torch_levels = [t for t, need in TORCH.items() if need <= flags]
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        for name, argv in commands(args, tmp / "x.hdf5").items():
            variants: list[tuple[str, dict[str, str]]] = []
            for i, core in enumerate(cores):
                env = {"OPENBLAS_CORETYPE": core}
                if i % 3 == 1:
                    env["NPY_DISABLE_CPU_FEATURES"] = "AVX2 FMA3"
                variants.append((f"OpenBLAS {core}" + (", numpy without AVX2" if i % 3 == 1 else ""), env))
            if name == "evaluate checkpoint":
                variants += [(f"torch {t}, MKL_CBWR=COMPATIBLE", {"ATEN_CPU_CAPABILITY": t, "MKL_CBWR": "COMPATIBLE"})
                             for t in torch_levels]
            ref = None
            say(f"\n{name}: dq {' '.join(a if not a.startswith(str(tmp)) else Path(a).name for a in argv)}")
            for j, (label, env) in enumerate(variants):
                for pinned in (True, False):
                    workers = str(1 + j % 2)
                    out = tmp / f"{name.replace(' ', '_')}_{j}_{pinned}.hdf5"
                    run_argv = [out.as_posix() if a == str(tmp / "x.hdf5") else a for a in argv]
                    if name != "evaluate checkpoint" or workers == "1":
                        run_argv += ["--workers", workers]
                    else:
                        workers = "1"
                    wall = _run(run_argv, env if pinned else {**env, "DQ_NUMERICS": "native"}, tmp)
                    sha = _sha(out)
                    ref = ref or sha
                    say(f"  {'pinned' if pinned else 'native':6} {label:44} {workers} worker(s)  {sha[:16]}  "
                        f"{'same' if sha == ref else 'DIFFERENT'}  ({wall:.1f} s)")
                    out.unlink()
        say("\ncost of pinning (same commands, 1 worker, this CPU's own kernels vs the pinned ones; wall s):")
        for name, argv in commands(args, tmp / "x.hdf5").items():
            walls: dict[str, list[float]] = {"pinned": [], "native": []}
            for _ in range(args.cost_rounds):
                for mode, env in (("pinned", {}), ("native", {"DQ_NUMERICS": "native"})):
                    out = tmp / "cost.hdf5"
                    walls[mode].append(_run([out.as_posix() if a == str(tmp / "x.hdf5") else a for a in argv], env, tmp))
                    out.unlink()
            pin_s, nat_s = min(walls["pinned"]), min(walls["native"])
            say(f"  {name:20} pinned {pin_s:6.1f} s  native {nat_s:6.1f} s  ratio {pin_s / nat_s:.3f} "
                f"(best of {args.cost_rounds}, process wall incl. about 5 s of imports; rounds {json.dumps(walls)})")
    say(f"load at end: {os.getloadavg()[0]:.2f}")
    log.write(args.out)


if __name__ == "__main__":
    main()
