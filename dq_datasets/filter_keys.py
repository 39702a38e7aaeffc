"""Write filter keys (named demo subsets) for any dataset the reader protocol opens: the one
entry point, :func:`add_filter_keys`, which picks the backend's place for them.

A robomimic HDF5 file takes them inside, as ``mask/<name>`` (:func:`~dq_datasets.hdf5.mask_files.add_masks`:
checked, written into a copy, read back, renamed over the file; the in-file reading and writing is
:mod:`dq_datasets.hdf5.masks`). A LeRobot or ACT folder is never modified: its keys go into
``<folder>.dq_filter_keys.json`` beside it (:mod:`dq_datasets.filter_key_lists`), with each key's
LeRobot episode indices (an ACT folder's: the ``N`` of ``episode_<N>.hdf5``), and
:func:`~dq_datasets.protocol.open_reader` lists them with the folder's own. Either way all keys of
one call appear together or none do; the name rule and the typed errors are the same in every
backend (:func:`~dq_datasets.schema.filter_key_name_problem`,
:class:`~dq_datasets.schema.FilterKeyExistsError`, :class:`~dq_datasets.schema.FilterKeyNotFoundError`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

__all__ = ["add_filter_keys"]


def add_filter_keys(path: str | Path, masks: Mapping[str, Iterable[str]], *, overwrite: bool = False) -> Path:
    """Write filter keys ``masks`` (``{name: demo names}``) for the dataset at ``path``; the
    file they went into (the HDF5 file itself, or the JSON file beside a LeRobot or ACT folder).

    Refuses an existing key unless ``overwrite`` (:class:`~dq_datasets.schema.FilterKeyExistsError`)
    and unknown or repeated demos (:class:`~dq_errors.InvalidArgument`) before writing anything.
    """
    p = Path(path)
    todo = {str(k): [str(n) for n in v] for k, v in masks.items()}
    if p.is_dir():
        from dq_datasets.act import ActReader, is_act_folder
        from dq_datasets.filter_key_lists import lists_path, write_lists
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
