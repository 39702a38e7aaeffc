"""Inject defects of the kinds the quality-metrics article names into a copy of a robomimic file, to measure which gate catches
each (used by ``bench_quality.py`` and ``tests/dq_quality``).

This edits HDF5 arrays in place with h5py on purpose: the dataset layer's writer refuses NaN,
mismatched lengths and the other defects, so corrupt files can only be made below it. Never
point it at a source file; :func:`inject` refuses to write into the project's ``datasets/``.
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from benchmarks._common import h5_dataset, h5_group

_DATASETS = Path(__file__).resolve().parents[1] / "datasets"  # the collected sources

__all__ = ["DEFECTS", "FRAME_DEFECTS", "FROZEN_FRAMES", "Defect", "inject"]


@dataclass(frozen=True)
class Defect:
    name: str
    gate: str  # the gate that must catch it
    rule: str  # and the rule


DEFECTS = {d.name: d for d in (
    Defect("nan", "schema", "finite"),
    Defect("action_spike", "schema", "action_range"),
    Defect("frozen_state", "schema", "frozen_sensor"),
    Defect("gripper_out_of_range", "schema", "proprio_range"),
    Defect("truncated_array", "schema", "lengths"),
    Defect("blank_frame", "schema", "blank_frames"),
    Defect("too_short", "kinematic", "duration_min"),
    Defect("joint_speed_spike", "kinematic", "joint_speed"),
    Defect("jerky_segment", "smoothness", "rms_jerk"),
)}
# Camera defects beyond the blank frame: they need a file with image observations (`dq render`).
FRAME_DEFECTS = {d.name: d for d in (
    Defect("black_frame", "schema", "black_frames"),
    Defect("frozen_frame", "schema", "frozen_frames"),
)}
FROZEN_FRAMES = 15  # frames the frozen_frame defect repeats


def _replace(grp: h5py.Group, name: str, data: np.ndarray) -> None:
    del grp[name]
    grp.create_dataset(name, data=data)


def _shorten(f: h5py.File, demo: str, steps: int) -> None:
    data = h5_group(f, "data")
    g = h5_group(data, demo)
    old = int(h5_dataset(g, "actions").shape[0])
    names: list[str] = []
    g.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
    for n in names:
        _replace(g, n, h5_dataset(g, n)[:steps])
    g.attrs["num_samples"] = np.int64(steps)
    if "total" in data.attrs:
        # h5py annotates attribute reads ndarray | Empty; a scalar attribute reads as a numpy scalar
        total = int(data.attrs["total"])  # pyright: ignore[reportArgumentType]
        data.attrs["total"] = np.int64(total - old + steps)


def inject(path: str | Path, demo: str, defect: str, *, step: int = 40) -> Defect:
    """Put ``defect`` (of :data:`DEFECTS` or :data:`FRAME_DEFECTS`) into ``demo`` of the file at
    ``path`` (a copy), from step ``step``; the camera defects go into its first image key."""
    p = Path(path).resolve()
    if p.is_relative_to(_DATASETS):
        raise ValueError(f"{p}: refusing to corrupt a shared source file; copy it first")
    d = {**DEFECTS, **FRAME_DEFECTS}[defect]
    with h5py.File(p, "r+") as f:
        g = h5_group(h5_group(f, "data"), demo)
        obs = h5_group(g, "obs")
        if defect == "nan":
            h5_dataset(obs, "robot0_eef_pos")[step, 0] = np.nan
        elif defect == "action_spike":
            h5_dataset(g, "actions")[step, 0] = 8.0  # a logging glitch: 8x the command range
        elif defect == "frozen_state":
            for k in list(obs.keys()):
                a = h5_dataset(obs, k)[()]
                a[step:step + 15] = a[step]
                h5_dataset(obs, k)[...] = a
        elif defect == "gripper_out_of_range":
            h5_dataset(obs, "robot0_gripper_qpos")[step:step + 5, 0] = 5.0  # 5 m: no finger opens that far
        elif defect == "truncated_array":
            _replace(obs, "object", h5_dataset(obs, "object")[:-10])
        elif defect in ("blank_frame", "black_frame", "frozen_frame"):
            keys = [k for k in obs.keys() if h5_dataset(obs, k).ndim == 4]
            if not keys:
                raise ValueError(f"{p}: no image observations; a {defect} needs a camera")
            frames = h5_dataset(obs, keys[0])
            if defect == "blank_frame":
                frames[step] = 128  # a constant grey picture
            elif defect == "black_frame":
                frames[step:step + 3] = 0
            else:
                frames[step + 1:step + FROZEN_FRAMES] = frames[step]  # the stream stalls on one picture
        elif defect == "too_short":
            _shorten(f, demo, 25)  # 1.25 s at 20 Hz
        elif defect == "joint_speed_spike":
            h5_dataset(obs, "robot0_joint_vel")[step:step + 3, 1] = 0.95 * 2.175  # 95 % of the rated limit
        elif defect == "jerky_segment":
            a = h5_dataset(obs, "robot0_eef_pos")[()]
            seg = slice(step, min(step + 30, len(a)))
            n = seg.stop - seg.start
            a[seg, 2] += 0.004 * (-1.0) ** np.arange(n)  # 4 mm chatter at the control rate
            h5_dataset(obs, "robot0_eef_pos")[...] = a
        else:
            raise KeyError(defect)
    return d
