"""The ACT / ALOHA episode-folder layout (tonyzhaozh/act, tonyzhaozh/aloha, MarkFzp/act-plus-plus).

A folder holds one HDF5 file per episode, ``episode_<N>.hdf5``, each with ``/action`` (T, 14),
``/observations/qpos`` and ``/observations/qvel`` (T, 14), ``/observations/effort`` on the real
robot, ``/observations/images/<camera>`` (T, 480, 640, 3) uint8 and the root attribute ``sim``.
act-plus-plus adds ``/base_action`` and JPEG-compressed cameras: the root attribute
``compress`` true, each camera a (T, padded length) uint8 array of ``cv2.imencode`` bytes, and
``/compress_len`` (cameras, T) the encoded length of each frame, cameras in the images group's
key order (depth cameras, ``*_depth``, stay uncompressed and have no row). The widths come from
the embodiment (:mod:`dq_embodiment.aloha`), not from here.

>>> episode_number("episode_12.hdf5"), episode_number("episode_x.hdf5")
(12, None)
>>> image_key("cam_high")
'cam_high_image'
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from dq_datasets.schema import DatasetFileNotFoundError, MalformedDatasetError

__all__ = ["ACTION", "QPOS", "QVEL", "EFFORT", "IMAGES", "BASE_ACTION", "COMPRESS_LEN", "SIM_ATTR", "COMPRESS_ATTR",
           "DEPTH_SUFFIX", "LISTED_INFO", "episode_number", "episode_files", "is_act_folder", "act_folder_identity", "image_key"]

ACTION = "action"
QPOS = "observations/qpos"
QVEL = "observations/qvel"
EFFORT = "observations/effort"
IMAGES = "observations/images"
BASE_ACTION = "base_action"
COMPRESS_LEN = "compress_len"
SIM_ATTR = "sim"
COMPRESS_ATTR = "compress"
DEPTH_SUFFIX = "_depth"
LISTED_INFO = "meta/info.json"  # a folder holding this is a LeRobot dataset, whatever else it holds

_EPISODE = re.compile(r"^episode_(\d+)\.hdf5$")


def episode_number(name: str) -> int | None:
    """``N`` of a file named ``episode_<N>.hdf5``, else ``None``."""
    m = _EPISODE.match(name)
    return int(m.group(1)) if m else None


def _candidates(root: Path) -> list[os.DirEntry[str]]:
    with os.scandir(root) as it:
        return [e for e in it if e.name.startswith("episode_") and e.name.endswith(".hdf5")]


def episode_files(root: Path) -> tuple[dict[int, Path], list[str]]:
    """``{N: file}`` of the folder's ``episode_<N>.hdf5`` files in numeric order, and the names of
    ``episode_*.hdf5`` files that are not one (``episode_3_old.hdf5``). Two files of the same ``N``
    (``episode_3.hdf5``, ``episode_03.hdf5``) are a :class:`MalformedDatasetError` naming both."""
    if not root.is_dir():
        raise DatasetFileNotFoundError(f"{root}: no such dataset folder")
    found: dict[int, Path] = {}
    ignored: list[str] = []
    for entry in sorted(_candidates(root), key=lambda e: e.name):
        n = episode_number(entry.name)
        if n is None or not entry.is_file():
            ignored.append(entry.name)
        elif n in found:
            raise MalformedDatasetError(str(root), f"{found[n].name} and {entry.name} are both episode {n}", field=entry.name)
        else:
            found[n] = Path(entry.path)
    return dict(sorted(found.items())), ignored


def is_act_folder(root: Path) -> bool:
    """Whether ``root`` is an ACT episode folder: ``episode_<N>.hdf5`` files and no ``meta/info.json``."""
    if not root.is_dir() or (root / LISTED_INFO).exists():
        return False
    return any(episode_number(e.name) is not None for e in _candidates(root))


def act_folder_identity(root: Path) -> str:
    """The version of an ACT folder: a digest of its episode files' names, sizes and mtimes."""
    files, _ = episode_files(root)
    lines = []
    for path in files.values():
        st = path.stat()
        lines.append(f"{path.name}|{st.st_size}|{st.st_mtime_ns}")
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()[:32]


def image_key(camera: str) -> str:
    """The obs key camera ``camera`` is read under (``<camera>_image``, as LeRobot's are)."""
    return camera if camera.endswith("image") else f"{camera}_image"
