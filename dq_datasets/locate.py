"""Where a dataset argument points: an existing path, or a LeRobot repo id in LeRobot's own cache.

``resolve_dataset("user/name")`` is ``$HF_LEROBOT_HOME/user/name`` when ``user/name`` is not an
existing path, as ``LeRobotDataset("user/name")`` finds a dataset it downloaded. The cache folder
is LeRobot 0.4's (``lerobot.utils.constants.HF_LEROBOT_HOME``): ``HF_LEROBOT_HOME`` if set
(``~`` expanded), else ``$HF_HOME/lerobot``, with ``HF_HOME`` as huggingface_hub reads it
(``~`` and ``$VARS`` expanded; default ``$XDG_CACHE_HOME/huggingface``, ``XDG_CACHE_HOME``
defaulting to ``~/.cache``). Nothing is downloaded.

>>> lerobot_home({"HF_LEROBOT_HOME": "/data/lr"}).as_posix()
'/data/lr'
>>> lerobot_home({"HF_HOME": "/hf"}).as_posix(), lerobot_home({"XDG_CACHE_HOME": "/xdg"}).as_posix()
('/hf/lerobot', '/xdg/huggingface/lerobot')
>>> is_repo_id("lerobot/aloha_sim_insertion_human"), is_repo_id("data/../x"), is_repo_id("/abs/path")
(True, False, False)
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path

from dq_datasets.schema import DatasetFileNotFoundError

__all__ = ["lerobot_home", "is_repo_id", "resolve_dataset"]

# The Hugging Face Hub's repo ids: namespace/name, letters, digits, "-", "_", "."; at most 96 each;
# neither part starts or ends with "-" or ".", none holds "--" or "..".
_PART = r"[A-Za-z0-9](?:[A-Za-z0-9._-]{0,94}[A-Za-z0-9])?"
_REPO_ID = re.compile(rf"^{_PART}/{_PART}$")


def lerobot_home(env: Mapping[str, str] | None = None) -> Path:
    """LeRobot's dataset cache folder under the environment ``env`` (default: this process's)."""
    env = os.environ if env is None else env
    if "HF_LEROBOT_HOME" in env:
        return Path(env["HF_LEROBOT_HOME"]).expanduser()
    xdg = env.get("XDG_CACHE_HOME", os.path.join(os.path.expanduser("~"), ".cache"))
    hf_home = env.get("HF_HOME", os.path.join(xdg, "huggingface"))
    return Path(os.path.expandvars(os.path.expanduser(hf_home))) / "lerobot"


def is_repo_id(text: str) -> bool:
    """Whether ``text`` has the form of a Hub repo id (``user/name``)."""
    return bool(_REPO_ID.match(text)) and ".." not in text and "--" not in text


def resolve_dataset(path_or_repo_id: str | Path) -> Path:
    """The dataset ``path_or_repo_id`` names: the path itself where it exists, else the LeRobot
    cache's copy of the repo id. Neither: :class:`~dq_datasets.schema.DatasetFileNotFoundError`
    naming the path tried and, for a repo id, the cache folder looked in."""
    p = Path(path_or_repo_id)
    if p.exists():
        return p
    text = str(path_or_repo_id)
    if is_repo_id(text):
        home = lerobot_home()
        cached = home / text
        if cached.exists():
            return cached
        raise DatasetFileNotFoundError(f"{text}: no such file or folder, and no LeRobot dataset {text!r} in the LeRobot "
                                       f"cache {home} (looked for {cached}; HF_LEROBOT_HOME or HF_HOME sets the cache)")
    raise DatasetFileNotFoundError(f"{p}: no such dataset file or folder")
