"""Atomic outputs: build in a temporary path beside the target, then ``os.replace``/rename into place.

An interrupted export or import (exception, Ctrl-C, kill -9) never leaves a half-written
dataset at the target path. A ``kill -9`` can leave the temporary ``.<name>.dq-tmp-<pid>-*``
beside it; the next run for the same target removes those whose process is gone.

>>> import tempfile, os
>>> with tempfile.TemporaryDirectory() as d:
...     target = Path(d) / "out"
...     with atomic_path(target, is_dir=True) as tmp:
...         _ = (tmp / "x.txt").write_text("hi")
...     sorted(os.listdir(d)), (target / "x.txt").read_text()
(['out'], 'hi')
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from dq_datasets.schema import DatasetFileNotFoundError, OutputExistsError

__all__ = ["atomic_path"]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _clean_stale(target: Path) -> None:
    for p in target.parent.glob(f".{target.name}.dq-tmp-*"):
        try:
            pid = int(p.name.rsplit(".dq-tmp-", 1)[1].split("-", 1)[0])
        except (IndexError, ValueError):
            continue
        if pid != os.getpid() and not _alive(pid):
            _remove(p)


@contextmanager
def atomic_path(target: str | Path, *, is_dir: bool, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success move it to ``target``, else delete it.

    ``is_dir``: the temporary path is created as an empty folder (otherwise it does not exist
    yet). An existing ``target`` raises ``FileExistsError`` before any work unless
    ``overwrite``; then it is replaced only once the new output is complete.
    """
    target = Path(target)
    if target.exists() and not overwrite:
        raise OutputExistsError(f"{target}: exists; pass overwrite=True (--overwrite) to replace it")
    if not target.parent.is_dir():
        raise DatasetFileNotFoundError(f"{target.parent}: no such folder for the output")
    _clean_stale(target)
    tmp = target.parent / f".{target.name}.dq-tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    if is_dir:
        tmp.mkdir()
    try:
        yield tmp
        if target.exists():
            if not overwrite:
                raise OutputExistsError(f"{target}: appeared while writing; the new output was discarded")
            old = target.parent / f".{target.name}.dq-tmp-{os.getpid()}-old-{uuid.uuid4().hex[:8]}"
            os.rename(target, old)
            os.rename(tmp, target)
            _remove(old)
        else:
            os.rename(tmp, target)
    except BaseException:
        _remove(tmp)
        raise
