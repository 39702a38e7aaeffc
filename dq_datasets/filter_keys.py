"""Write filter keys (named demo subsets) for any dataset the reader protocol opens.

A robomimic HDF5 file takes them inside, as ``mask/<name>`` (:func:`~dq_datasets.hdf5.mask_files.add_masks`:
checked, written into a copy, read back, renamed over the file). A LeRobot folder is never
modified: its keys go into ``<folder>.dq_filter_keys.json`` beside it (:mod:`dq_datasets.lerobot.lists`),
with each key's LeRobot episode indices (an ACT folder's: the ``N`` of ``episode_<N>.hdf5``), and
:func:`~dq_datasets.protocol.open_reader` lists them with the folder's own. Either way all keys of one call appear together or none do.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

__all__ = ["add_filter_keys"]


def add_filter_keys(path: str | Path, masks: Mapping[str, Iterable[str]], *, overwrite: bool = False) -> Path:
    """Write filter keys ``masks`` (``{name: demo names}``) for the dataset at ``path``; the
    file they went into (the HDF5 file itself, or the JSON file beside a LeRobot folder).

    Refuses an existing key unless ``overwrite`` (:class:`~dq_datasets.hdf5.masks.FilterKeyExistsError`)
    and unknown or repeated demos (:class:`~dq_errors.InvalidArgument`) before writing anything.
    """
    p = Path(path)
    todo = {str(k): [str(n) for n in v] for k, v in masks.items()}
    if p.is_dir():
        from dq_datasets.act import ActReader, is_act_folder
        from dq_datasets.lerobot.lists import lists_path, write_lists
        from dq_datasets.lerobot.reader import LeRobotReader

        if not todo:
            return lists_path(p)
        with ActReader(p) if is_act_folder(p) else LeRobotReader(p) as r:
            index = {d: r.episode_index(d) for d in r.demos()}
            existing = set(r.filter_keys())
        return write_lists(p, todo, index, existing, overwrite=overwrite)
    from dq_datasets.hdf5.mask_files import add_masks

    add_masks(p, todo, overwrite=overwrite)
    return p
