"""A watchdog for what libhdf5 itself cannot bound (see :func:`probe_attributes`).

Some corruptions (zeroed storage of a string attribute, measured in DQ's fuzz runs) make
libhdf5 spin inside an attribute read and never return; no Python-level timeout can interrupt
C code. Operations that read *every* attribute of the demos they touch (``to_hdf5``'s group
copy, the LeRobot export) therefore first read those attributes in a child process with a time
limit, and the reader does the same for ``/data``'s attributes (``@env_args``) once per file
version: a child that does not finish is killed and the file refused with
:class:`~dq_datasets.schema.MalformedDatasetError`.

On Linux the child is a fork of the calling process (h5py is already loaded, so a probe costs
the fork and the reads, a few milliseconds); it is made while holding h5py's global lock, so
no other thread of the caller is inside libhdf5 at that moment, and it ends with ``os._exit``
(no handlers of the caller run in it). Elsewhere the child is a fresh interpreter (about 0.3 s
more). ``DQ_HDF5_WATCHDOG_S`` sets the limit in seconds (default 60; ``0`` turns the probe off).
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import h5py
import h5py._objects as h5objects
import h5py.h5o as h5o

from dq_datasets.hdf5.attributes import AttributeReads
from dq_datasets.schema import InvalidArgument, MalformedDatasetError

__all__ = ["Probe", "probe_attributes", "probe_data_attributes", "start_probe", "DEFAULT_TIMEOUT_S"]

# File versions (path, mtime, size) whose /data attributes were probed in this process.
_PROBED: set[tuple[str, int, int]] = set()
_PROBED_MAX = 4096

DEFAULT_TIMEOUT_S = 60.0

# The child's reads, for a child that is a fresh interpreter (``_read_attributes`` below).
_PROBE = """
import sys
from dq_datasets.hdf5.watchdog import _read_attributes
_read_attributes(sys.argv[2], sys.argv[3:], deep=sys.argv[1] == "deep")
"""
_FORK = sys.platform.startswith("linux")


def _read_all(oid: Any, reads: AttributeReads) -> dict[str, Any] | None:
    """Every attribute of ``oid`` by name, or ``None`` when one did not read (all are tried)."""
    out: dict[str, Any] | None = {}
    for i in range(reads.count(oid)):
        try:
            got = reads.read(oid, i)
        except Exception:
            out = None  # unreadable: the caller's own read names it
            continue
        if out is not None and got is not None:
            out[got[0]] = got[1]
    return out


def _with_attributes(group: Any) -> list[bytes]:
    """Paths of the objects under ``group`` that have attributes."""
    out: list[bytes] = []
    h5o.visit(group, lambda name, info: out.append(name) if info.num_attrs else None, info=True)
    return out


def _read_attributes(path: str, demos: Sequence[str], deep: bool = True) -> dict[str, dict[str, Any] | None]:
    """Read every attribute of ``/data``, of ``demos`` and (``deep``) of every object under them
    (what the child does; corrupt storage may make it spin); return each demo's own attributes
    as read (``None`` for a demo with one that did not read)."""
    values: dict[str, dict[str, Any] | None] = {}
    try:  # default locking first: a file this process already holds open must be opened the same way
        f = h5py.File(path, "r")
    except OSError:  # held for writing by another process
        f = h5py.File(path, "r", locking=False)
    with f:
        data, reads = f["data"].id, AttributeReads()
        _read_all(data, reads)
        for d in demos:
            try:
                g = h5o.open(data, d.encode("utf-8", "surrogateescape"))
            except KeyError:
                continue
            values[d] = _read_all(g, reads)
            if not deep or not isinstance(g, h5py.h5g.GroupID):
                continue
            for name in _with_attributes(g):
                _read_all(h5o.open(g, name), reads)
    return values


def _timeout(timeout_s: float | None) -> float:
    if timeout_s is not None:
        return float(timeout_s)
    raw = os.environ.get("DQ_HDF5_WATCHDOG_S", str(DEFAULT_TIMEOUT_S))
    try:
        return float(raw)
    except ValueError as exc:
        raise InvalidArgument(f"DQ_HDF5_WATCHDOG_S={raw!r}: must be a number of seconds (0: off)") from exc


def _version(path: str | Path) -> tuple[str, int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (str(Path(path).resolve()), st.st_mtime_ns, st.st_size)


def probe_data_attributes(path: str | Path) -> None:
    """:func:`probe_attributes` of ``/data`` only (``@env_args`` and the like), once per file
    version per process: the reader calls it before its first ``/data`` string attribute read.
    Any probe of the file counts (every probe reads ``/data``'s attributes)."""
    key = _version(path)
    if key is not None and key not in _PROBED:
        probe_attributes(path, [], deep=False)


def probe_attributes(path: str | Path, demos: Sequence[str], timeout_s: float | None = None, *, deep: bool = True) -> None:
    """Read the attributes of ``/data`` and ``demos`` of ``path`` (``deep``: and of every object
    under them, as a group copy does) in a child process; refuse the file if that does not
    finish within ``timeout_s`` (default: ``DQ_HDF5_WATCHDOG_S`` or 60 s; 0: no probe).

    A child that fails for another reason is ignored: the caller's own read then raises the
    typed error with the details.
    """
    with start_probe(path, demos, timeout_s, deep=deep):
        pass


def start_probe(path: str | Path, demos: Sequence[str], timeout_s: float | None = None, *, deep: bool = True,
                keep: bool = False) -> Probe:
    """:func:`probe_attributes` started, not waited for: use as a context manager, whose exit
    waits for the child (raising as :func:`probe_attributes` does) or, when the block raised,
    stops it. The caller may meanwhile do work that reads no attribute values.

    ``keep``: the child also sends back the attributes of each demo as it read them
    (:attr:`Probe.values`, ``{demo: {name: value}}``; a demo with an attribute that did not read,
    or every demo where the child is not a fork, is left out: the caller reads those itself).
    """
    return Probe(str(path), list(demos), _timeout(timeout_s), deep, keep)


class Probe:
    """A running attribute probe (see :func:`start_probe`)."""

    def __init__(self, path: str, demos: list[str], limit: float, deep: bool, keep: bool = False) -> None:
        self.path, self.limit = path, limit
        self.status: int | None = None
        self.values: dict[str, dict[str, Any]] = {}
        self._version = _version(path)
        self._pid, self._pipe = 0, -1
        self._child: subprocess.Popen[bytes] | None = None
        self._started = time.monotonic()
        if limit <= 0:
            self.status = 0
        elif _FORK:
            self._pid, self._pipe = _fork(path, demos, deep, keep)
        else:
            # Demo names go on the command line; pass at most a few thousand (the rest are read in-process).
            args = [sys.executable, "-c", _PROBE, "deep" if deep else "demos", path, *demos[:5000]]
            self._child = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def __enter__(self) -> Probe:
        return self

    def __exit__(self, exc_type: object, *_: object) -> None:
        if exc_type is not None:
            self.stop()
            return
        self.wait()

    def wait(self) -> int:
        """Wait for the child; its exit status (0: every attribute read), or
        :class:`MalformedDatasetError` when it ran past the limit (it is then killed)."""
        if self.status is None:
            remaining = max(0.0, self._started + self.limit - time.monotonic())
            if self._pid:
                self.status, values = _wait_fork(self._pid, self._pipe, remaining)
                self.values = {d: v for d, v in values.items() if v is not None}
            else:
                self.status = _wait_child(self._child, remaining)
            self._pid, self._pipe, self._child = 0, -1, None
        if self.status == _TIMED_OUT:
            raise MalformedDatasetError(
                self.path, f"reading its attributes did not finish within {self.limit:g} s (corrupt attribute storage "
                "makes libhdf5 spin); refused (DQ_HDF5_WATCHDOG_S sets the limit)", field="attributes")
        if self._version is not None:  # /data's attributes of this file version are known to read
            if len(_PROBED) >= _PROBED_MAX:
                _PROBED.clear()
            _PROBED.add(self._version)
        return self.status

    def stop(self) -> None:
        """Stop the child without waiting for its verdict."""
        if self._pid:
            os.close(self._pipe)
            _reap(self._pid)
        elif self._child is not None:
            self._child.kill()
            self._child.wait()
        self._pid, self._pipe, self._child = 0, -1, None


_TIMED_OUT = -1


def _fork(path: str, demos: list[str], deep: bool, keep: bool) -> tuple[int, int]:
    """Fork the child; its pid and the read end of a pipe on which it writes, once its reads are
    done, one byte and (``keep``) the demos' attribute values, pickled."""
    read_end, write_end = os.pipe()
    with h5objects.phil:  # no other thread is inside libhdf5 while the process is copied
        pid = os.fork()
        if pid == 0:  # the child: read, report, then leave at once whatever happened
            code = 1
            try:
                os.close(read_end)
                values = _read_attributes(path, demos, deep)
                payload = b""
                if keep:
                    try:
                        payload = pickle.dumps(values, protocol=pickle.HIGHEST_PROTOCOL)
                    except Exception:
                        payload = b""  # the caller reads them itself
                _write_all(write_end, b"\x01" + payload)
                code = 0
            finally:
                os._exit(code)
    os.close(write_end)
    return pid, read_end


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _wait_fork(pid: int, pipe: int, limit: float) -> tuple[int, dict[str, Any]]:
    """(exit status, attribute values sent) of forked child ``pid`` (status 0: it read
    everything), or ``_TIMED_OUT`` when it sent nothing within ``limit`` seconds (it is then
    killed). Its first byte marks the end of its reads: the rest is only being written."""
    chunks: list[bytes] = []
    try:
        ready, _, _ = select.select([pipe], [], [], limit)
        if not ready:
            return _TIMED_OUT, {}
        while chunk := os.read(pipe, 1 << 20):
            chunks.append(chunk)
        _, status = os.waitpid(pid, 0)  # it is leaving now
        pid = 0
    finally:
        os.close(pipe)
        if pid:
            _reap(pid)
    data = b"".join(chunks)
    if status != 0 or data[:1] != b"\x01":
        return 1, {}  # a child that failed is ignored; only time counts
    values: Any = {}
    if len(data) > 1:
        try:
            values = pickle.loads(data[1:])
        except Exception:
            values = {}
    return 0, values if isinstance(values, dict) else {}


def _reap(pid: int) -> None:
    """Kill and collect child ``pid`` if it is still there."""
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass


def _wait_child(child: subprocess.Popen[bytes] | None, limit: float) -> int:
    """Exit status of interpreter ``child``, or ``_TIMED_OUT`` after ``limit`` seconds (then killed)."""
    if child is None:
        return 0
    try:
        return 0 if child.wait(timeout=limit) == 0 else 1
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()
        return _TIMED_OUT
