"""Filter keys of a folder dataset (LeRobot, ACT), kept beside it: ``<folder>.dq_filter_keys.json``.

A LeRobot or ACT folder is a source DQ never modifies, and neither format has a place for named
episode subsets, so what DQ would write as robomimic filter keys (the quality pipeline's accepted /
review / rejected sets, review decisions) goes into one JSON file next to the folder::

    {"schema": "dq-filter-keys/1", "dataset": "<folder name>",
     "filter_keys": {"dq_accepted": {"episodes": [0, 3], "demos": ["demo_0", "demo_3"]}, ...}}

``episodes`` are LeRobot episode indices, what ``LeRobotDataset(repo_id, episodes=[...])``
takes (an ACT folder's: the ``N`` of ``episode_<N>.hdf5``); ``demos`` the demo names DQ's reader
gives them. The file is replaced atomically (all keys of one write appear together).
:class:`~dq_datasets.lerobot.reader.LeRobotReader` lists these keys with the ones the export
carried in its sidecar; a key here wins over one of the same name there. Writing filter keys
for any dataset goes through :func:`dq_datasets.filter_keys.add_filter_keys`.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dq_datasets.atomic import atomic_write_text
from dq_datasets.schema import FilterKeyExistsError, InvalidArgument, MalformedDatasetError, filter_key_name_problem

__all__ = ["LISTS_SCHEMA", "lists_path", "read_lists", "write_lists"]

LISTS_SCHEMA = "dq-filter-keys/1"


def lists_path(root: str | Path) -> Path:
    """Where the filter keys of the folder dataset ``root`` are kept (beside it)."""
    p = Path(root)
    return p.with_name(p.name + ".dq_filter_keys.json")


def _load(root: Path) -> dict[str, Any]:
    path = lists_path(root)
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise MalformedDatasetError(str(path), f"not JSON: {exc}") from None
    keys = data.get("filter_keys") if isinstance(data, dict) else None
    if not isinstance(data, dict) or data.get("schema") != LISTS_SCHEMA or not isinstance(keys, dict):
        raise MalformedDatasetError(str(path), f"not a {LISTS_SCHEMA} file (schema and a filter_keys object)", field="schema")
    return keys


def read_lists(root: str | Path, demos: list[str]) -> dict[str, list[str]]:
    """``{filter key: demo names}`` kept beside ``root`` (empty when there is no file); a key
    naming a demo that is not one of ``demos`` is malformed (file and key named)."""
    root = Path(root)
    known = set(demos)
    out: dict[str, list[str]] = {}
    for name, entry in _load(root).items():
        names = entry.get("demos") if isinstance(entry, dict) else None
        field = f"filter_keys/{name}/demos"
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise MalformedDatasetError(str(lists_path(root)), "must be a list of demo names", field=field)
        missing = [n for n in names if n not in known]
        if missing:
            raise MalformedDatasetError(str(lists_path(root)), f"names demos not in {root}: {missing[:10]}", field=field)
        out[str(name)] = names
    return out


def write_lists(root: str | Path, masks: Mapping[str, list[str]], index: Mapping[str, int],
                existing: set[str], *, overwrite: bool = False) -> Path:
    """Add or replace filter keys ``masks`` (``{name: demo names}``) beside ``root``; the file.

    ``index`` maps each demo name of the folder to its episode index; ``existing`` are
    the keys the folder has already (sidecar and this file). Every key is checked before
    anything is written: a bad name or an unknown or repeated demo raises
    :class:`~dq_errors.InvalidArgument`, an existing key without ``overwrite``
    :class:`~dq_datasets.schema.FilterKeyExistsError`.
    """
    root = Path(root)
    for name, names in masks.items():
        problem = filter_key_name_problem(name)
        if problem is not None:
            raise InvalidArgument(f"{root}: {problem}")
        bad = [n for n in names if n not in index]
        dupes = [n for n, c in Counter(names).items() if c > 1]
        if bad or dupes:
            why = ([f"not demos of the folder: {bad[:10]}"] if bad else []) + ([f"listed more than once: {dupes[:10]}"] if dupes else [])
            raise InvalidArgument(f"{root}: filter key {name!r} rejected, " + "; ".join(why))
        if name in existing and not overwrite:
            raise FilterKeyExistsError(f"{root}: filter key {name!r} exists; pass overwrite=True to replace it")
    keys = _load(root)
    keys.update({name: {"episodes": [index[n] for n in names], "demos": list(names)} for name, names in masks.items()})
    out = lists_path(root)
    atomic_write_text(out, json.dumps({"schema": LISTS_SCHEMA, "dataset": root.name,
                                       "filter_keys": dict(sorted(keys.items()))}, indent=1))
    return out
