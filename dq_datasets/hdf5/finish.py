"""Finishing touches on a file a :class:`~dq_datasets.hdf5.writer.RobomimicWriter` just wrote
(used by the LeRobot importer): final demo names, filter keys, exact ``/data`` attributes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dq_datasets.hdf5.layout import as_group, guard_h5, open_h5
from dq_datasets.hdf5.masks import write_mask

__all__ = ["finish_file"]


def finish_file(
    path: Path,
    renames: Sequence[tuple[str, str]],
    masks: Mapping[str, Sequence[str]],
    *,
    data_attrs: Mapping[str, Any] | None = None,
    env_args: str | None = None,
    replace_env_args: bool = False,
) -> None:
    """Rename demos (``(written, final)`` pairs, applied through temporary names so swaps work),
    write ``masks`` and set ``data_attrs`` on ``/data``; with ``replace_env_args`` set
    ``@env_args`` to ``env_args`` (``None``: remove the writer's placeholder).

    Meant for a new file that is not yet in place (the importer renames it in afterwards).
    """
    with guard_h5(path), open_h5(path, "r+") as f:
        data = as_group(f["data"], path, field="data")
        if any(w != n for w, n in renames):
            for i, (w, _) in enumerate(renames):
                data.move(w, f"dq_tmp_{i}")
            for i, (_, n) in enumerate(renames):
                data.move(f"dq_tmp_{i}", n)
        for key, demos in masks.items():
            write_mask(f, key, list(demos), overwrite=True)
        for key, value in (data_attrs or {}).items():
            data.attrs[key] = value
        if replace_env_args:
            if env_args is not None:
                data.attrs["env_args"] = env_args
            elif "env_args" in data.attrs:  # the source had none; the writer needed a placeholder
                del data.attrs["env_args"]
