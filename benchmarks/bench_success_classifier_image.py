"""Gate 4's image success classifier against the low-dim one, on the same held-out episodes of a
labelled MH-like set with real failed attempts (``dq collect --preset square-mh --keep-failures``).

Reads each episode once (low-dim features, the last ``--frames`` frames rendered from its last
states where the file has none, its failure kind), splits once (stratified by kind, seeded),
trains both classifiers on the same training episodes and reports held-out accuracy, precision,
recall and confusion for each, and accuracy per failure kind (:mod:`dq_quality.classifier_compare`).

    dq collect --preset square-mh --keep-failures --episodes-per-operator 100 --out mh_failures.hdf5
    benchmarks/near_misses.py --out near_misses.hdf5 --n 120
    benchmarks/bench_success_classifier_image.py --file mh_failures.hdf5 --file near_misses.hdf5 \
        --out benchmarks/results/success_classifier_image.txt
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._common import machine  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--file", type=Path, action="append", required=True,
                    help="labelled robomimic file (repeatable: pooled before the split)")
    ap.add_argument("--frames", type=int, default=2)
    ap.add_argument("--size", type=int, default=84)
    ap.add_argument("--width", type=int, default=16)
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--shift", type=int, default=4)
    ap.add_argument("--holdout", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None, help="results file to write (else stdout only)")
    a = ap.parse_args()

    import torch

    from dq_quality.classifier_compare import compare, labelled_episodes
    from dq_quality.image_classifier import ImageOptions

    torch.set_num_threads(a.threads)
    load0 = os.getloadavg()
    opts = ImageOptions(size=a.size, frames=a.frames, width=a.width, epochs=a.epochs, shift=a.shift)
    t0 = time.perf_counter()
    episodes = labelled_episodes(a.file, opts)
    t_read = time.perf_counter() - t0
    t0 = time.perf_counter()
    img, _, cmp = compare(episodes, opts, holdout=a.holdout, seed=a.seed)
    t_fit = time.perf_counter() - t0
    load1 = os.getloadavg()
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1]).stdout.strip()
    kinds = Counter(e.kind for e in episodes)
    kind_of = {f"{Path(e.file).name}:{e.demo}": e.kind for e in episodes}
    held = Counter(kind_of[name] for name in cmp.test)
    files = " ".join(f"--file {f.name}" for f in a.file)
    cmd = (f"benchmarks/bench_success_classifier_image.py {files} --frames {a.frames} --size {a.size} "
           f"--width {a.width} --epochs {a.epochs} --shift {a.shift} --holdout {a.holdout} --seed {a.seed} "
           f"--threads {a.threads}")
    lines = [
        "# Gate 4's success classifiers on the same held-out episodes: image (ResNet-18 from scratch, last frames) vs low-dim (logistic regression)",
        f"# command: {cmd}",
        f"# revision: {rev}",
        f"# machine: {machine()}; load average at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, "
        f"at end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}",
        f"# {', '.join(f.name for f in a.file)}: {len(episodes)} labelled episodes: "
        + ", ".join(f"{k} {n}" for k, n in sorted(kinds.items())),
        f"# split: stratified by kind, holdout {a.holdout}, seed {a.seed}: train {cmp.image.n_train}, held out "
        f"{cmp.image.n_test} (" + ", ".join(f"{k} {n}" for k, n in sorted(held.items())) + ")",
        f"# image: camera {opts.camera}, {opts.frames} last frames per episode at {opts.size}x{opts.size}, width "
        f"{opts.width}, {opts.epochs} epochs, random shift {opts.shift} px; final training loss {img.losses[-1]:.4f}",
        f"# time: reading + last frames {t_read:.0f} s, training both + validation {t_fit:.0f} s "
        f"({a.threads} torch thread{'s' if a.threads != 1 else ''})",
        "",
        f"{'classifier':<12} {'accuracy':>8} {'precision':>9} {'recall':>6}  confusion [[tn, fp], [fn, tp]]  doubtful",
    ]
    for name, rep in (("image", cmp.image), ("low-dim", cmp.lowdim)):
        lines.append(f"{name:<12} {rep.accuracy:8.3f} {rep.precision:9.3f} {rep.recall:6.3f}  {str(rep.confusion):<30} {rep.doubtful:>8}")
    lines += ["", f"{'held-out kind':<14} {'episodes':>8} {'image acc':>9} {'low-dim acc':>11}"]
    for kind, row in cmp.by_kind.items():
        lines.append(f"{kind:<14} {int(row['n']):8d} {row['image']:9.3f} {row['lowdim']:11.3f}")
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if a.out is not None:
        a.out.write_text(text)


if __name__ == "__main__":
    main()
