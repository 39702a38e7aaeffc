"""Checks run *inside* the isolated LeRobot 0.4.4 environment (see tools/lerobot_env.sh).

This file imports LeRobot, torch and numpy 2, none of which the project's own environment has;
the project's side (tools/lerobot_driver.py) prepares inputs as .npz/.json and calls:

  python tools/lerobot_check.py check --root DIR --expected EXP.npz [--episodes 1,3]
      Load DIR with LeRobotDataset(repo_id, root=DIR) (and with episodes=[...]) and compare
      frame counts, episode boundaries, feature shapes, values (float32 tolerance), the task,
      and meta/stats.json against LeRobot's own stats code; run quantile normalisation. Video
      features: the frames LeRobot decodes at each frame's timestamp (__getitem__) against the
      source frames (mean and max absolute error, reported; bounded by --video-mean-tol) and,
      where EXP.npz holds them as ``decoded__<feature>``, against DQ's own decoding
      (bounded by --video-dq-tol, in 0..255 levels).
  python tools/lerobot_check.py write --root DIR --input IN.npz [--dtype float32]
      Write IN.npz's episodes with LeRobot's own create/add_frame/save_episode/finalize
      (optional arrays: per-column names of state/env/action, robot_type, per-frame success as
      next.success, robomimic env_args JSON kept in meta/info.json by LeRobot's own write_info).

Both print one JSON line (the last line of stdout) and exit non-zero on a failed check.
"""

# LeRobot lives only in that isolated environment, not in the project's: its imports cannot resolve here.
# pyright: reportMissingImports=false

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # everything is local; never reach for the hub

import numpy as np  # noqa: E402

REPO_ID = "dq/check"
# LeRobot's video decoder here: torchcodec needs FFmpeg's shared libraries on the system (this
# environment's pip wheels do not bring them), so decode with LeRobot's PyAV backend (its fallback).
VIDEO_BACKEND = "pyav"


class CheckFailed(AssertionError):
    pass


def _require(cond: bool, message: str) -> None:
    if not cond:
        raise CheckFailed(message)


def _close(a: np.ndarray, b: np.ndarray, what: str, atol: float = 1e-6, rtol: float = 1e-6) -> None:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    _require(a.shape == b.shape, f"{what}: shape {a.shape} != expected {b.shape}")
    bad = ~np.isclose(a, b, atol=atol, rtol=rtol)
    _require(not bad.any(), f"{what}: {int(bad.sum())} values differ, e.g. {a[bad][:3]} vs {b[bad][:3]}")


def _column(ds, name: str) -> np.ndarray:
    values = ds.hf_dataset[name]  # through LeRobot's hf_transform_to_torch
    return np.stack([v.numpy() if hasattr(v, "numpy") else np.asarray(v) for v in values])


def _expected(exp: dict, name: str, rows: np.ndarray) -> np.ndarray:
    arr = exp[name][rows]
    if name.startswith("observation.images."):
        return arr.transpose(0, 3, 1, 2).astype(np.float32) / 255.0  # LeRobot gives CHW floats in [0, 1]
    return arr.astype(np.float32) if arr.dtype.kind == "f" else arr


def _check_video(ds, exp: dict, rows: np.ndarray, names: list[str], label: str, mean_tol: float, dq_tol: float) -> dict:
    """LeRobot's decoded frames (``ds[j]``, at frame j's timestamp) against the source frames and DQ's decoding."""
    out: dict = {}
    if not names:
        return out
    for name in names:
        src_err, dq_err, dq_mean = [], [], []
        for j in range(len(rows)):
            got = ds[j][name].numpy() * 255.0  # CHW float in [0, 1]
            want = exp[name][rows[j]].transpose(2, 0, 1).astype(np.float64)
            _require(got.shape == want.shape, f"{label} {name} frame {j}: shape {got.shape} != {want.shape}")
            src_err.append(np.abs(got - want))
            key = "decoded__" + name
            if key in exp:
                d = np.abs(got - exp[key][rows[j]].transpose(2, 0, 1).astype(np.float64))
                dq_err.append(float(d.max()))
                dq_mean.append(float(d.mean()))
        err = np.stack(src_err)
        mean = float(err.mean())
        _require(mean <= mean_tol, f"{label} {name}: LeRobot's frames are off the source by {mean:.2f} levels on average (> {mean_tol})")
        out[name] = {"frames": len(rows), "source_mean_abs": mean, "source_max_abs": float(err.max()),
                     "source_psnr_db": float(10 * np.log10(255.0**2 / max(float(np.mean(err**2)), 1e-12)))}
        if dq_err:
            worst = max(dq_err)
            _require(worst <= dq_tol, f"{label} {name}: LeRobot's and DQ's decoded frames differ by up to {worst:.1f} levels (> {dq_tol})")
            out[name].update({"dq_max_abs": worst, "dq_mean_abs": float(np.mean(dq_mean))})
    return out


def _check_values(ds, exp: dict, rows: np.ndarray, names: list[str], label: str) -> None:
    for name in names:
        got = _column(ds, name)
        want = _expected(exp, name, rows)
        if got.ndim == 1 and want.ndim == 2 and want.shape[1] == 1:
            want = want[:, 0]
        _close(got, want, f"{label} {name}")
        shape = tuple(ds.features[name]["shape"])
        if name.startswith("observation.images."):
            _require(got.shape[1:] == (shape[2], shape[0], shape[1]), f"{label} {name}: frames {got.shape[1:]} vs feature shape {shape}")
        else:
            _require(got.shape[1:] == shape or (shape == (1,) and got.ndim == 1), f"{label} {name}: frames {got.shape[1:]} vs feature shape {shape}")
    # __getitem__ (LeRobot's training path) at episode starts, ends and a few frames between
    picks = sorted(set(np.linspace(0, len(rows) - 1, min(len(rows), 25)).astype(int).tolist()))
    for j in picks:
        item = ds[j]
        _require(int(item["index"]) == int(exp["index"][rows[j]]), f"{label} frame {j}: index {int(item['index'])}")
        _require(item["task"] == str(exp["task"]), f"{label} frame {j}: task {item['task']!r} != {str(exp['task'])!r}")
        for name in names:
            want = _expected(exp, name, rows[j : j + 1])[0]
            _close(item[name].numpy().reshape(np.shape(want)), want, f"{label} __getitem__({j}) {name}")


def _check_stats(ds, exp: dict, names: list[str]) -> dict:
    from lerobot.datasets.compute_stats import aggregate_stats, get_feature_stats, sample_indices

    stats = ds.meta.stats
    want_keys = {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
    worst = {}
    lengths = exp["lengths"]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    for name in names:
        _require(name in stats, f"stats.json has no {name!r}")
        _require(want_keys <= set(stats[name]), f"stats[{name!r}] lacks {sorted(want_keys - set(stats[name]))}")
        data = exp[name]
        if name.startswith("observation.images."):
            parts = []
            for s, n in zip(starts, lengths):
                # float64: LeRobot 0.4.4 squares uint8 frames in place (overflow), so its own image
                # std is wrong; DQ's is the true std, checked against LeRobot's code on floats.
                frames = data[s : s + n][sample_indices(int(n))].transpose(0, 3, 1, 2).astype(np.float64)
                st = get_feature_stats(frames, axis=(0, 2, 3), keepdims=True)
                parts.append({k: v if k == "count" else np.squeeze(v / 255.0, axis=0) for k, v in st.items()})
            ref = aggregate_stats([{name: p} for p in parts])[name]
            tol_q = 2.0 / 5000 + 1e-9
        else:
            ref = get_feature_stats(data, axis=0, keepdims=data.ndim == 1)
            span = np.asarray(ref["max"], dtype=np.float64) - np.asarray(ref["min"], dtype=np.float64)
            tol_q = 2.0 * span / 5000 + 1e-9
        ours = {k: np.asarray(v, dtype=np.float64) for k, v in stats[name].items()}
        _require(int(ours["count"].reshape(-1)[0]) == int(np.asarray(ref["count"]).reshape(-1)[0]),
                 f"stats[{name!r}].count {ours['count']} != {ref['count']}")
        for k in ("min", "max", "mean", "std"):
            _close(ours[k], np.asarray(ref[k], dtype=np.float64).reshape(ours[k].shape), f"stats[{name!r}].{k}", atol=1e-6)
        for k in ("q01", "q10", "q50", "q90", "q99"):
            diff = np.abs(ours[k] - np.asarray(ref[k], dtype=np.float64).reshape(ours[k].shape))
            _require(bool((diff <= np.broadcast_to(tol_q, diff.shape)).all()),
                     f"stats[{name!r}].{k}: off LeRobot's histogram estimate by {diff.max()} (> bin width)")
            worst[f"{name}/{k}"] = float(diff.max())
    return worst


def _check_normalisation(ds) -> None:
    import torch
    from lerobot.configs.types import FeatureType, NormalizationMode
    from lerobot.datasets.utils import dataset_to_policy_features
    from lerobot.processor.converters import create_transition
    from lerobot.processor.normalize_processor import NormalizerProcessorStep

    feats = {k: v for k, v in dataset_to_policy_features(ds.features).items() if v.type != FeatureType.VISUAL}
    norm_map = {FeatureType.STATE: NormalizationMode.QUANTILES, FeatureType.ENV: NormalizationMode.QUANTILES,
                FeatureType.ACTION: NormalizationMode.QUANTILES}
    step = NormalizerProcessorStep(features=feats, norm_map=norm_map, stats=ds.meta.stats)
    item = ds[0]
    obs = {k: item[k][None].float() for k in feats if k != "action" and k in item}
    out = step(create_transition(observation=obs, action=item["action"][None].float()))
    for value in list(out[list(out)[0]].values()) + [out[list(out)[1]]]:
        if isinstance(value, torch.Tensor):
            _require(bool(torch.isfinite(value).all()), "quantile normalisation gave non-finite values")


def check(root: str, expected: str, episodes: list[int] | None, video_mean_tol: float = 8.0, video_dq_tol: float = 2.0) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    exp = dict(np.load(expected, allow_pickle=False))
    lengths = exp["lengths"].astype(int)
    names = [str(n) for n in exp["feature_names"]]
    ds = LeRobotDataset(REPO_ID, root=root, video_backend=VIDEO_BACKEND)
    videos = [n for n in names if n in ds.meta.video_keys]
    columns = [n for n in names if n not in videos]
    _require(len(ds) == int(lengths.sum()), f"{len(ds)} frames, expected {int(lengths.sum())}")
    _require(ds.num_episodes == len(lengths), f"{ds.num_episodes} episodes, expected {len(lengths)}")
    _require(ds.fps == int(exp["fps"]), f"fps {ds.fps} != {int(exp['fps'])}")
    ends = np.cumsum(lengths)
    _require(list(ds.meta.episodes["dataset_from_index"]) == (ends - lengths).tolist(), "dataset_from_index differs")
    _require(list(ds.meta.episodes["dataset_to_index"]) == ends.tolist(), "dataset_to_index differs")
    _require(list(ds.meta.episodes["length"]) == lengths.tolist(), "episode lengths differ")
    rows = np.arange(int(lengths.sum()))
    _check_values(ds, exp, rows, columns, "all")
    video = _check_video(ds, exp, rows, videos, "all", video_mean_tol, video_dq_tol)
    _require(_column(ds, "episode_index").tolist() == np.repeat(np.arange(len(lengths)), lengths).tolist(), "episode_index column")
    _require(_column(ds, "frame_index").tolist() == np.concatenate([np.arange(n) for n in lengths]).tolist(), "frame_index column")
    worst = _check_stats(ds, exp, names)
    _check_normalisation(ds)
    result = {"frames": len(ds), "episodes": ds.num_episodes, "features": names, "quantile_max_diff": worst}
    if video:
        result["video"] = video
    if episodes:
        sub = LeRobotDataset(REPO_ID, root=root, episodes=episodes, video_backend=VIDEO_BACKEND)
        want_rows = np.concatenate([np.arange(ends[e] - lengths[e], ends[e]) for e in sorted(episodes)])
        _require(len(sub) == len(want_rows), f"episodes={episodes}: {len(sub)} frames, expected {len(want_rows)}")
        _require(_column(sub, "index").tolist() == want_rows.tolist(), f"episodes={episodes}: wrong frames")
        _check_values(sub, exp, want_rows, columns, f"episodes={episodes}")
        _check_video(sub, exp, want_rows, videos, f"episodes={episodes}", video_mean_tol, video_dq_tol)
        result["subset_frames"] = len(sub)
    return result


def convert_v21(root: str) -> dict:
    """Convert the v2.1 folder ``root`` in place with LeRobot's own converter (offline: a local root, no push)."""
    from pathlib import Path

    from lerobot.datasets.v30.convert_dataset_v21_to_v30 import convert_dataset

    p = Path(root)
    convert_dataset(repo_id=p.name, root=str(p.parent), push_to_hub=False)
    info = json.loads((p / "meta" / "info.json").read_text())
    return {"codebase_version": info["codebase_version"], "total_frames": info["total_frames"]}


def load_episodes(root: str, episodes: list[int]) -> dict:
    """What ``LeRobotDataset(root=..., episodes=...)`` loads: its frame count and episode indices."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    sub = LeRobotDataset(REPO_ID, root=root, episodes=episodes, video_backend=VIDEO_BACKEND)
    got = sorted({int(e) for e in _column(sub, "episode_index").tolist()})
    return {"frames": len(sub), "episode_indices": got}


def write(root: str, input_path: str, dtype: str, video: bool = False) -> dict:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    data = dict(np.load(input_path, allow_pickle=False))
    lengths = data["lengths"].astype(int)
    fps, task = int(data["fps"]), str(data["task"])
    vec = {"observation.state": "state", "observation.environment_state": "env", "action": "action"}
    features = {}
    for name, key in vec.items():
        if key in data:
            names = [str(n) for n in data[f"{key}_names"]] if f"{key}_names" in data else None
            features[name] = {"dtype": dtype, "shape": (int(data[key].shape[1]),), "names": names}
    features["next.reward"] = {"dtype": dtype, "shape": (1,), "names": None}
    features["next.done"] = {"dtype": "bool", "shape": (1,), "names": None}
    if "success" in data:
        features["next.success"] = {"dtype": "bool", "shape": (1,), "names": None}
    robot_type = str(data["robot_type"]) if "robot_type" in data else None
    cams = [k for k in data if k.startswith("image_")]
    for k in cams:
        features[f"observation.images.{k[6:]}"] = {"dtype": "video" if video else "image", "shape": tuple(data[k].shape[1:]),
                                                   "names": ["height", "width", "channels"]}
    t0, c0 = time.perf_counter(), time.process_time()
    ds = LeRobotDataset.create(REPO_ID, fps=fps, features=features, root=root, robot_type=robot_type, use_videos=video,
                               image_writer_threads=4 if cams else 0)
    if "env_args" in data:  # a converter's extra info.json key: LeRobot's write_info keeps it
        ds.meta.info["env_args"] = json.loads(str(data["env_args"]))
    start = 0
    for n in lengths:
        for t in range(start, start + n):
            frame = {name: data[key][t].astype(dtype) for name, key in vec.items() if key in data}
            frame["next.reward"] = np.array([data["reward"][t]], dtype=dtype)
            frame["next.done"] = np.array([bool(data["done"][t])])
            if "success" in data:
                frame["next.success"] = np.array([bool(data["success"][t])])
            for k in cams:
                frame[f"observation.images.{k[6:]}"] = data[k][t]
            frame["task"] = task
            ds.add_frame(frame)
        ds.save_episode()
        start += n
    ds.finalize()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    back = LeRobotDataset(REPO_ID, root=root, video_backend=VIDEO_BACKEND)  # LeRobot loads what it wrote
    _require(len(back) == int(lengths.sum()), f"LeRobot reads {len(back)} frames back, wrote {int(lengths.sum())}")
    if "env_args" in data:
        _require(back.meta.info.get("env_args") == json.loads(str(data["env_args"])), "env_args not kept in meta/info.json")
    return {"frames": int(lengths.sum()), "episodes": len(lengths), "seconds": seconds, "cpu_seconds": cpu,
            "frames_per_s": int(lengths.sum()) / seconds}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check")
    c.add_argument("--root", required=True)
    c.add_argument("--expected", required=True)
    c.add_argument("--episodes", default="")
    c.add_argument("--video-mean-tol", type=float, default=8.0, help="mean |LeRobot's frames - source| bound, 0..255 levels")
    c.add_argument("--video-dq-tol", type=float, default=2.0, help="max |LeRobot's frames - DQ's decoded frames| bound")
    w = sub.add_parser("write")
    w.add_argument("--root", required=True)
    w.add_argument("--input", required=True)
    w.add_argument("--dtype", default="float32")
    w.add_argument("--video", action="store_true", help="camera frames as video features (LeRobot's default encoder)")
    v = sub.add_parser("convert-v21", help="convert a v2.1 folder to v3.0 in place with LeRobot's converter")
    v.add_argument("--root", required=True)
    e = sub.add_parser("episodes", help="load a subset of episodes with LeRobotDataset(..., episodes=...)")
    e.add_argument("--root", required=True)
    e.add_argument("--episodes", required=True, help="comma-separated episode indices")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "convert-v21":
            result = {"ok": True, **convert_v21(args.root)}
        elif args.cmd == "episodes":
            result = {"ok": True, **load_episodes(args.root, [int(x) for x in args.episodes.split(",") if x.strip()])}
        elif args.cmd == "check":
            eps = [int(e) for e in args.episodes.split(",") if e.strip()]
            result = {"ok": True, **check(args.root, args.expected, eps or None, args.video_mean_tol, args.video_dq_tol)}
        else:
            result = {"ok": True, **write(args.root, args.input, args.dtype, args.video)}
    except CheckFailed as exc:
        print(json.dumps({"ok": False, "error": str(exc)}))
        return 1
    except Exception as exc:  # LeRobot itself refused the dataset: that is a failed check too
        import traceback

        print(json.dumps({"ok": False, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()[-3000:]}))
        return 1
    import lerobot

    result["lerobot"] = getattr(lerobot, "__version__", "?")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
