"""A watchdog for what libhdf5 itself cannot bound (see :func:`probe_attributes`).

Some corruptions (zeroed storage of a string attribute, measured in DQ's fuzz runs) make
libhdf5 spin inside an attribute read and never return; no Python-level timeout can interrupt
C code. Operations that read *every* attribute of the demos they touch (``to_hdf5``'s group
copy, the LeRobot export) therefore first read those attributes in a child process with a time
limit, and the reader does the same for ``/data``'s attributes (``@env_args``) once per file
version: a child that does not finish is killed and the file refused with
:class:`~dq_datasets.schema.MalformedDatasetError`. The probe costs one interpreter start
(about 0.3 s) plus the attribute reads. ``DQ_HDF5_WATCHDOG_S`` sets the limit in seconds
(default 60; ``0`` turns the probe off).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from dq_datasets.schema import InvalidArgument, MalformedDatasetError

__all__ = ["probe_attributes", "probe_data_attributes", "DEFAULT_TIMEOUT_S"]

# File versions (path, mtime, size) whose /data attributes were probed in this process.
_PROBED: set[tuple[str, int, int]] = set()
_PROBED_MAX = 4096

DEFAULT_TIMEOUT_S = 60.0

# Runs in the child: read every attribute of /data, the given demos and everything under them.
_PROBE = """
import sys, h5py
path, demos = sys.argv[1], sys.argv[2:]
def read_all(obj):
    for k in obj.attrs.keys():
        try:
            obj.attrs[k]
        except Exception:
            pass
with h5py.File(path, "r") as f:
    data = f["data"]
    read_all(data)
    for d in demos:
        g = data.get(d)
        if g is None:
            continue
        read_all(g)
        g.visititems(lambda name, obj: read_all(obj))
"""


def _timeout(timeout_s: float | None) -> float:
    if timeout_s is not None:
        return float(timeout_s)
    raw = os.environ.get("DQ_HDF5_WATCHDOG_S", str(DEFAULT_TIMEOUT_S))
    try:
        return float(raw)
    except ValueError as exc:
        raise InvalidArgument(f"DQ_HDF5_WATCHDOG_S={raw!r}: must be a number of seconds (0: off)") from exc


def probe_data_attributes(path: str | Path) -> None:
    """:func:`probe_attributes` of ``/data`` only (``@env_args`` and the like), once per file
    version per process: the reader calls it before its first ``/data`` string attribute read."""
    try:
        st = os.stat(path)
    except OSError:
        return
    key = (str(Path(path).resolve()), st.st_mtime_ns, st.st_size)
    if key in _PROBED:
        return
    probe_attributes(path, [])
    if len(_PROBED) >= _PROBED_MAX:
        _PROBED.clear()
    _PROBED.add(key)


def probe_attributes(path: str | Path, demos: Sequence[str], timeout_s: float | None = None) -> None:
    """Read the attributes of ``demos`` of ``path`` in a child process; refuse the file if that
    does not finish within ``timeout_s`` (default: ``DQ_HDF5_WATCHDOG_S`` or 60 s; 0: no probe).

    A child that fails for another reason is ignored: the caller's own read then raises the
    typed error with the details.
    """
    limit = _timeout(timeout_s)
    if limit <= 0:
        return
    # Demo names go on the command line; pass at most a few thousand (the rest are read in-process).
    args = [sys.executable, "-c", _PROBE, str(path), *list(demos)[:5000]]
    env = dict(os.environ, HDF5_USE_FILE_LOCKING=os.environ.get("HDF5_USE_FILE_LOCKING", "FALSE"))
    try:
        subprocess.run(args, timeout=limit, capture_output=True, env=env, check=False)
    except subprocess.TimeoutExpired as exc:
        raise MalformedDatasetError(
            str(path), f"reading its attributes did not finish within {limit:g} s (corrupt attribute storage "
            "makes libhdf5 spin); refused (DQ_HDF5_WATCHDOG_S sets the limit)", field="attributes"
        ) from exc
