"""Review clips from LeRobot video: AV1 decode speed on one core, against real time.

A review clip of a real robot's episode starts from its camera video: 480x640 AV1 (LeRobot's
defaults: SVT-AV1, ``yuv420p``, GOP 2, CRF 30, preset 12). The reader decodes it with PyAV
(:class:`dq_datasets.lerobot.video.VideoDecoder`, to RGB frames), then
:func:`dq_quality.clips.write_clips` cuts the clip. This script

* encodes a test video with DQ's own encoder (:class:`~dq_datasets.lerobot.video.VideoFiles`):
  ``--seconds`` of 480x640 frames at ``--fps``, a moving gradient under per-pixel noise (so the
  encoder cannot skip the frames), or takes ``--video FILE`` (any AV1 MP4, e.g. a LeRobot set's);
* pins the process to one core (``os.sched_setaffinity``: PyAV's decoder threads share it) and
  decodes the whole video ``--rounds`` times with ``VideoDecoder.episode``, timing each round;
* reports decoded frames per second (median round, and CPU seconds), the ratio against real
  time (``--fps`` frames a second of video), which decoder PyAV used, and the time of one
  review clip end to end (the LeRobot reader decoding a one-episode folder plus ``write_clips``).

    .venv/bin/python benchmarks/bench_review_clips.py [--seconds 10] [--fps 30] [--video FILE] [--out FILE]
"""

from __future__ import annotations

import dq_numerics.auto  # noqa: F401  (first: pins the kernels numpy and torch load with)
import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _common import ResultsLog  # noqa: E402

from dq_datasets.lerobot.video import VideoDecoder, VideoFiles  # noqa: E402

HEIGHT, WIDTH = 480, 640


def _frames(n: int, seed: int) -> np.ndarray:
    """``n`` 480x640 RGB frames: a gradient moving 4 px a frame under uniform noise of +-12 levels."""
    rng = np.random.default_rng(seed)
    x = np.arange(WIDTH)[None, :] + 4 * np.arange(n)[:, None]
    base = (128 + 100 * np.sin(2 * np.pi * x / WIDTH)).astype(np.int16)
    img = np.repeat(base[:, None, :], HEIGHT, axis=1)[..., None] + np.array([0, 20, -20], dtype=np.int16)
    img = img + rng.integers(-12, 13, img.shape, dtype=np.int16)
    return np.clip(img, 0, 255).astype(np.uint8)


def _encode(root: Path, seconds: float, fps: int) -> Path:
    files = VideoFiles(root, "observation.images.front", fps, 500.0, 1000)
    files.add(_frames(int(round(seconds * fps)), 0))
    files.close()
    assert files.first_path is not None
    return files.first_path


def _probe(path: Path) -> tuple[int, str, int, int]:
    """Frames, the decoder PyAV picks, height and width of ``path``'s first video stream."""
    import av

    with av.open(str(path)) as f:
        s = f.streams.video[0]
        n = sum(1 for _ in f.decode(s))
        return n, s.codec_context.name, s.height, s.width


def _decode_round(path: Path, n: int, fps: int) -> tuple[float, float]:
    dec = VideoDecoder(path.parent)
    t, c = time.perf_counter(), time.process_time()
    frames = dec.episode(path, 0.0, n, fps, 0, "bench")
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    dec.close()
    assert frames.shape[0] == n
    return wall, cpu


def _one_clip(work: Path, path: Path, n: int, fps: int) -> float:
    """Seconds from a one-episode LeRobot folder holding ``path``'s frames to its written review clip."""
    from dq_quality.clips import write_clips
    from tests.dq_report.lerobot_folder import write_folder

    root = work / "folder"
    frames = np.stack(list(_decoded(path, n, fps)))
    joints = np.zeros((n, 6))
    write_folder(root, [joints], [f"j{i}.pos" for i in range(6)], fps=fps, robot_type="so101_follower",
                 cameras={"observation.images.front": [frames]})
    t = time.perf_counter()
    write_clips(root, {"demo_0": []}, work / "clips")
    return time.perf_counter() - t


def _decoded(path: Path, n: int, fps: int) -> np.ndarray:
    dec = VideoDecoder(path.parent)
    try:
        return dec.episode(path, 0.0, n, fps, 0, "bench")
    finally:
        dec.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="length of the test video")
    ap.add_argument("--fps", type=int, default=30, help="frames a second of video (real time)")
    ap.add_argument("--video", type=Path, help="decode this AV1 MP4 instead of a test video")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--core", type=int, default=None, help="the core to pin to (default: the last one allowed)")
    ap.add_argument("--no-clip", action="store_true", help="skip the end-to-end clip timing")
    ap.add_argument("--out", type=Path, help="also write the lines to this results file")
    a = ap.parse_args()
    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1's banner off
    allowed = sorted(os.sched_getaffinity(0))
    core = a.core if a.core is not None else allowed[-1]
    log = ResultsLog("bench_review_clips.py", f"pinned to core {core} of {len(allowed)} allowed")
    work = Path(tempfile.mkdtemp(prefix="bench_review_clips_"))
    try:
        t = time.perf_counter()
        path = a.video or _encode(work, a.seconds, a.fps)
        if a.video is None:
            log.say(f"test video: {a.seconds:g} s at {a.fps} fps, {HEIGHT}x{WIDTH}, SVT-AV1 (LeRobot's defaults), "
                    f"{path.stat().st_size / 1e6:.2f} MB, encoded in {time.perf_counter() - t:.1f} s (all cores)")
        n, codec, h, w = _probe(path)
        log.say(f"video: {path.name}, {n} frames {h}x{w}; PyAV {__import__('av').__version__} decodes with {codec}")
        os.sched_setaffinity(0, {core})
        _decode_round(path, min(n, 10), a.fps)  # warm: imports, codec open
        rounds = [_decode_round(path, n, a.fps) for _ in range(a.rounds)]
        fps = [n / wall for wall, _ in rounds]
        cpu_fps = [n / cpu for _, cpu in rounds]
        med = statistics.median(fps)
        log.say(f"decode to RGB on one core: median {med:.1f} frames/s over {a.rounds} rounds "
                f"(min {min(fps):.1f}, max {max(fps):.1f}); by CPU time {statistics.median(cpu_fps):.1f} frames/s")
        ratio = med / a.fps
        log.say(f"against real time ({a.fps} fps): {ratio:.2f}x -> {'at or above' if ratio >= 1 else 'BELOW'} real time")
        if not a.no_clip:
            s = _one_clip(work, path, n, a.fps)
            log.say(f"one review clip end to end on one core (reader decoding the {n / a.fps:.1f} s episode + write_clips): {s:.2f} s")
        log.say(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    log.write(a.out)


if __name__ == "__main__":
    main()
