"""The JPEG camera frames of act-plus-plus episode files, decoded as act-plus-plus decodes them.

act-plus-plus writes each frame with ``cv2.imencode('.jpg', frame)`` into a zero-padded row and
reads it back with ``cv2.imdecode(row, 1)`` (OpenCV, 3 channels); this module does the same, so
the arrays are the ones ACT trains on (channel order included: what went into ``imencode`` comes
out). The decoding is lossy against the frames the robot saw; OpenCV is the only decoder used:
without it (:func:`decoder_available` false) readers skip those cameras and say so.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dq_datasets.schema import MalformedDatasetError

__all__ = ["DECODER", "decoder_available", "decode_frames"]

DECODER = "OpenCV cv2.imdecode (as act-plus-plus reads them)"


def _cv2() -> Any | None:
    try:
        import cv2
    except ImportError:
        return None
    return cv2


def decoder_available() -> bool:
    """Whether OpenCV (``cv2``) can be imported here."""
    return _cv2() is not None


def decode_frames(rows: np.ndarray, lengths: np.ndarray | None, path: Path, demo: str, field: str) -> np.ndarray:
    """``(T, H, W, 3)`` uint8 frames of the padded JPEG ``rows`` (``(T, L)`` uint8); ``lengths``
    (``T``) the encoded length of each frame (``/compress_len``'s row), or ``None`` to hand the
    whole padded row to the decoder as act-plus-plus does. A frame that does not decode, a length
    outside its row, or frames of different sizes raise :class:`MalformedDatasetError` naming file,
    episode, field and frame."""
    cv2 = _cv2()
    if cv2 is None:
        raise MalformedDatasetError(str(path), "JPEG-compressed frames and OpenCV (cv2) is not installed", demo, field)
    frames: list[np.ndarray] = []
    for t, row in enumerate(rows):
        buf = row
        if lengths is not None:
            n = float(lengths[t])
            if not n.is_integer() or not 0 < n <= row.shape[0]:
                raise MalformedDatasetError(str(path), f"frame {t}: compress_len {lengths[t]!r} is not a length within the "
                                            f"row's {row.shape[0]} bytes", demo, field)
            buf = row[: int(n)]
        img = cv2.imdecode(np.ascontiguousarray(buf), cv2.IMREAD_COLOR)
        if img is None:
            raise MalformedDatasetError(str(path), f"frame {t}: not a JPEG image OpenCV can decode", demo, field)
        if frames and img.shape != frames[0].shape:
            raise MalformedDatasetError(str(path), f"frame {t}: {img.shape} differs from frame 0's {frames[0].shape}", demo, field)
        frames.append(img)
    if not frames:
        return np.zeros((0, 0, 0, 3), dtype=np.uint8)
    return np.stack(frames)
