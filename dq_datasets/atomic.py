"""Atomic outputs: write to a temporary path beside the target, then rename it into place.

Every package that writes files (the dataset layer, policies, the quality pipeline, the report,
the study) imports this one module, so it lives in ``dq_datasets``: the lowest floor that all of
those writers sit above. The temporary path is in the target's folder (same filesystem, so the
final ``os.replace``/``os.rename`` is atomic) and is removed when the write fails; an
interrupted write (exception, Ctrl-C) never leaves a half-written file or folder at the target.

- :func:`atomic_write_bytes` / :func:`atomic_write_text`: a whole file from memory;
- :func:`atomic_file`: a temporary file path for writers that want a path (safetensors, HDF5,
  CSV, ``shutil.copyfile``), moved to the target when the block ends without error;
- :func:`atomic_path`: a file or a folder, refusing an existing target unless ``overwrite``
  (the dataset exports and imports).

Temporary names are ``.<name>.dq-tmp-<pid>-<random>``. A ``kill -9`` can leave one beside the
target; :func:`atomic_path` removes those whose process is gone the next time it writes there.

>>> import tempfile, os
>>> with tempfile.TemporaryDirectory() as d:
...     target = Path(d) / "out"
...     with atomic_path(target, is_dir=True) as tmp:
...         _ = (tmp / "x.txt").write_text("hi")
...     _ = atomic_write_text(Path(d) / "note.txt", "ok")
...     sorted(os.listdir(d)), (target / "x.txt").read_text()
(['note.txt', 'out'], 'hi')
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from dq_datasets.schema import DatasetFileNotFoundError, OutputExistsError

__all__ = ["atomic_file", "atomic_path", "atomic_write_bytes", "atomic_write_text"]


def _temp_beside(target: Path, tag: str = "") -> Path:
    return target.parent / f".{target.name}.dq-tmp-{os.getpid()}-{tag}{uuid.uuid4().hex[:8]}"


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


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_file(target: str | Path, *, fsync: bool = False) -> Iterator[Path]:
    """Yield a temporary file path beside ``target`` (not created); on success replace ``target``
    with it (an existing ``target`` is overwritten), else delete it.

    ``fsync``: flush the file to disk before the rename (for power loss, not only process death).
    """
    target = Path(target)
    tmp = _temp_beside(target)
    try:
        yield tmp
        if fsync:
            _fsync(tmp)
        os.replace(tmp, target)
    finally:
        _remove(tmp)  # gone already after a successful replace


def atomic_write_bytes(target: str | Path, data: bytes, *, fsync: bool = False) -> Path:
    """Write ``data`` to ``target`` atomically (replacing it); returns ``target``."""
    target = Path(target)
    with atomic_file(target, fsync=fsync) as tmp:
        tmp.write_bytes(data)
    return target


def atomic_write_text(target: str | Path, text: str, *, fsync: bool = False) -> Path:
    """Write ``text`` as UTF-8 to ``target`` atomically (replacing it); returns ``target``."""
    return atomic_write_bytes(target, text.encode("utf-8"), fsync=fsync)


@contextmanager
def atomic_path(target: str | Path, *, is_dir: bool, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success move it to ``target``, else delete it.

    ``is_dir``: the temporary path is created as an empty folder (otherwise it does not exist
    yet). An existing ``target`` raises :class:`~dq_datasets.schema.OutputExistsError` before
    any work unless ``overwrite``; then it is replaced only once the new output is complete.
    """
    target = Path(target)
    if target.exists() and not overwrite:
        raise OutputExistsError(f"{target}: exists; pass overwrite=True (--overwrite) to replace it")
    if not target.parent.is_dir():
        raise DatasetFileNotFoundError(f"{target.parent}: no such folder for the output")
    _clean_stale(target)
    tmp = _temp_beside(target)
    if is_dir:
        tmp.mkdir()
    try:
        yield tmp
        if target.exists():
            if not overwrite:
                raise OutputExistsError(f"{target}: appeared while writing; the new output was discarded")
            old = _temp_beside(target, "old-")
            os.rename(target, old)
            os.rename(tmp, target)
            _remove(old)
        else:
            os.rename(tmp, target)
    except BaseException:
        _remove(tmp)
        raise
