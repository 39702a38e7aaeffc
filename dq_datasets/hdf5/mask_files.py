"""Filter keys written into a robomimic file on disk: one key (:func:`add_mask`) or several in one
atomic step (:func:`add_masks`), checked read-only first, written into a copy, read back, then
renamed over the source (the in-file layout is :mod:`dq_datasets.hdf5.masks`).
"""

from __future__ import annotations

import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path

from dq_datasets.atomic import atomic_file
from dq_datasets.hdf5.layout import H5_CLOSE_ERRORS, guard_h5, open_h5
from dq_datasets.hdf5.masks import check_mask, write_mask
from dq_datasets.hdf5.reader import RobomimicReader
from dq_datasets.hdf5.watchdog import file_version, vouch
from dq_datasets.schema import DatasetFileNotFoundError, DatasetWriteError, MalformedDatasetError

__all__ = ["add_mask", "add_masks"]


def add_mask(path: str | Path, name: str, demo_names: Iterable[str], *, overwrite: bool = False) -> None:
    """Open an existing file for writing, write one filter key (:func:`write_mask`), close it.

    The path-level entry point for views that materialise a selection as a filter key; see
    :func:`add_masks` for how the write is made safe.
    """
    add_masks(path, {name: demo_names}, overwrite=overwrite)


def add_masks(path: str | Path, masks: Mapping[str, Iterable[str]], *, overwrite: bool = False) -> None:
    """Write several filter keys into an existing file in one atomic step.

    The write cannot damage the source: the file is first checked read-only (its HDF5
    structure and storage (:meth:`RobomimicReader.check_storage`: unreadable metadata and
    external links are refused; a demo whose arrays disagree in length may still be named, as a
    quality gate's rejection list names it) and every check of the new keys), then the keys are
    written into a copy beside it, the copy is read back, and only then renamed over the source.
    (Writing in place is not safe: HDF5 rewrites a corrupt file's metadata when a read-write
    handle closes, even after a failed write.) Costs one copy of the file (page-cache speed)
    whatever the number of keys, and readers see all of them or none.
    """
    p = Path(path)
    if not p.is_file():
        raise DatasetFileNotFoundError(f"{p}: no such dataset file")
    todo = {str(k): [str(n) for n in v] for k, v in masks.items()}
    if not todo:
        return
    source = file_version(p)
    with RobomimicReader(p) as r:
        _ = r.env_args  # parsed, and so checked
        for demo in r.demos():
            r.check_storage(demo)
        for key in r.filter_keys():
            r.mask(key)
        for name, names in todo.items():
            check_mask(r._f, name, names, overwrite=overwrite)  # noqa: SLF001 - same package
    with atomic_file(p) as tmp:
        shutil.copyfile(p, tmp)
        shutil.copymode(p, tmp)
        f = open_h5(tmp, "r+")
        fields = ", ".join(f"mask/{name}" for name in todo)
        try:
            for name, names in todo.items():
                with guard_h5(p, field=f"mask/{name}"):
                    write_mask(f, name, names, overwrite=overwrite)
        finally:
            try:
                f.close()  # libhdf5 flushes the copy's metadata here, and can fail on a damaged source's
            except H5_CLOSE_ERRORS as exc:
                raise DatasetWriteError(str(p), f"writing the filter keys failed when libhdf5 flushed the copy "
                                        f"({type(exc).__name__}: {exc}); the source is unchanged and the copy removed",
                                        field=fields) from exc
        vouch(tmp, source)  # the source's bytes, probed, plus the keys libhdf5 wrote here
        with RobomimicReader(tmp) as back:
            for name, names in todo.items():
                if back.mask(name) != names:
                    raise MalformedDatasetError(str(p), "filter key did not read back as written; source left unchanged",
                                                field=f"mask/{name}")
    vouch(p, source)  # renamed into place: the same bytes
