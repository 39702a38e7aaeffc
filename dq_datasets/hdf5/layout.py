"""Shared pieces of the robomimic HDF5 layout: names, demo ordering, attribute codec, opening.

The layout is robomimic's HDF5 dataset layout. This module adds what DQ needs on top:

* ``/data@dq_format`` (int64) marks a file this package has written to. In such a file every
  finished demo carries ``@dq_complete = True``, written as the demo's *last* attribute; a demo
  group without it is the remains of an interrupted write (see :mod:`.writer`).
* Per-episode metadata is stored as demo attributes (see :func:`encode_metadata`).
"""

from __future__ import annotations

import functools
import json
import re
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import h5py.h5d
import h5py.h5g
import h5py.h5l
import numpy as np
from h5py._hl.compat import filename_decode

from dq_datasets.hdf5.attributes import AttributeView
from dq_datasets.schema import (
    DatasetFileNotFoundError,
    DatasetLockedError,
    MalformedDatasetError,
)
from dq_errors import DQError

__all__ = [
    "DQ_FORMAT",
    "DQ_FORMAT_ATTR",
    "COMPLETE_ATTR",
    "JSON_ATTRS_ATTR",
    "RESERVED_ATTRS",
    "STEP_FIELDS",
    "demo_index",
    "sort_demos",
    "encode_metadata",
    "decode_attrs",
    "open_h5",
    "open_group",
    "is_finite",
    "ClosingContext",
    "H5_ERRORS",
    "guard_h5",
    "guarded",
    "foreign_storage",
    "link_problem",
    "link_name",
    "link_resolves",
    "external_link",
    "stored_outside",
    "int_attr",
    "text_value",
    "parse_json",
    "MAX_ARRAY_BYTES",
    "MAX_UNWRITTEN_BYTES",
    "never_written",
    "MAX_JSON_BYTES",
    "H5_CLOSE_ERRORS",
    "as_group",
    "as_dataset",
]

# What h5py / libhdf5 / numpy raise on a corrupt file (not on bad arguments from DQ's own code):
# libhdf5 errors surface as KeyError / RuntimeError / OSError / ValueError / TypeError from
# h5py's low-level calls; undecodable strings as UnicodeError; absurd declarations as
# OverflowError / MemoryError; JSON nested too deep as RecursionError.
H5_ERRORS: tuple[type[BaseException], ...] = (
    KeyError, RuntimeError, OSError, ValueError, TypeError, IndexError, AttributeError,
    UnicodeError, OverflowError, MemoryError, RecursionError, SystemError,
)
# A declared array larger than this is refused before it is read (a 4 KB file can declare
# 10^8 rows); override per reader with ``RobomimicReader(path, max_array_bytes=...)``.
MAX_ARRAY_BYTES = 1 << 31
# Data a dataset declares but its file never wrote (read as the fill value), in bytes, beyond which a
# whole-demo read refuses it; override with ``max_unwritten_bytes=`` (the LeRobot export's option).
MAX_UNWRITTEN_BYTES = 64 << 20
# JSON attributes (``@env_args``, metadata) longer than this are refused before parsing.
MAX_JSON_BYTES = 64 << 20


# What closing an HDF5 file can raise (libhdf5 flushes metadata then).
H5_CLOSE_ERRORS = (OSError, RuntimeError, ValueError, KeyError)


@contextmanager
def guard_h5(
    path: str | Path, demo: str | None = None, field: str | None = None, extra: tuple[type[BaseException], ...] = ()
) -> Iterator[None]:
    """Turn what a corrupt file makes h5py raise into :class:`MalformedDatasetError`.

    DQ's own typed errors pass through unchanged. ``extra``: more exception types to convert
    (the LeRobot reader adds pyarrow's).
    """
    try:
        yield
    except DQError:
        raise
    except H5_ERRORS + extra as exc:
        raise MalformedDatasetError(str(path), f"unreadable ({type(exc).__name__}: {_short(exc)})", demo, field) from exc


def _short(exc: BaseException, limit: int = 300) -> str:
    text = str(exc)
    return text if len(text) <= limit else text[:limit] + "..."


def guarded(method: Callable[..., Any]) -> Callable[..., Any]:
    """Decorator for reader methods ``(self, demo?, ...)``: :func:`guard_h5` naming ``self.path``
    and the demo (first positional argument, when it is a string)."""

    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        demo = args[0] if args and isinstance(args[0], str) else None
        with guard_h5(getattr(self, "path", "?"), demo):
            return method(self, *args, **kwargs)

    return wrapper


def as_group(obj: object, path: str | Path, demo: str | None = None, field: str | None = None) -> h5py.Group:
    """``obj`` if it is an HDF5 group, else :class:`MalformedDatasetError`."""
    if not isinstance(obj, h5py.Group):
        raise MalformedDatasetError(str(path), f"must be a group, found {type(obj).__name__}", demo, field)
    return obj


def as_dataset(obj: object, path: str | Path, demo: str | None = None, field: str | None = None) -> h5py.Dataset:
    """``obj`` if it is an HDF5 dataset, else :class:`MalformedDatasetError`."""
    if not isinstance(obj, h5py.Dataset):
        raise MalformedDatasetError(str(path), f"must be a dataset, found {type(obj).__name__}", demo, field)
    return obj


def link_name(name: bytes) -> str | bytes:
    """A link name as h5py's ``Group.keys()`` gives it: UTF-8 text, else the bytes."""
    try:
        return name.decode("utf-8")
    except UnicodeDecodeError:
        return name


def link_resolves(parent: h5py.h5g.GroupID, name: bytes) -> bool:
    """``name in group``: the link exists and resolves (a dangling soft or external link does not)."""
    return bool(h5py.h5g._path_valid(parent, name, None))


def external_link(parent: h5py.h5g.GroupID, name: bytes) -> str | None:
    """Why entry ``name`` of group ``parent`` must not be followed (an external link to a file
    that resolves), or ``None``."""
    if not link_resolves(parent, name) or parent.links.get_info(name).type != h5py.h5l.TYPE_EXTERNAL:
        return None
    filename, target = parent.links.get_val(name)
    return f"is an external link to {filename_decode(filename)}:{link_name(target)!s}"


def stored_outside(ds: h5py.h5d.DatasetID) -> str | None:
    """Why dataset ``ds`` reads bytes outside its file (external raw storage, a virtual
    dataset), or ``None``."""
    dcpl = ds.get_create_plist()
    count = dcpl.get_external_count()
    if count > 0:
        names = [filename_decode(dcpl.get_external(i)[0]) for i in range(count)]
        return f"stores its data in external file(s) {names[:3]}"
    if dcpl.get_layout() == h5py.h5d.VIRTUAL:
        return "is a virtual dataset (its data lives in other files)"
    return None


def never_written(ds: h5py.h5d.DatasetID, limit: int) -> str | None:
    """Why dataset ``ds`` is refused for declaring more than ``limit`` bytes its file does not
    hold (chunks, or contiguous storage, never written: they read as the fill value, so a tiny
    file can declare a million-step demo), or ``None``. Small unwritten arrays pass (a fill value
    is a legitimate constant array); compact datasets and external or virtual storage (see
    :func:`stored_outside`) are not judged here."""
    space = ds.get_space()
    try:
        shape = space.shape or ()
    finally:
        space.close()
    if not shape or 0 in shape:
        return None
    itemsize = ds.dtype.itemsize
    dcpl = ds.get_create_plist()
    layout = dcpl.get_layout()
    if layout == h5py.h5d.CHUNKED:
        chunk = dcpl.get_chunk()
        needed = int(np.prod([-(-s // c) for s, c in zip(shape, chunk)], dtype=object))
        stored = ds.get_num_chunks()
        unwritten = min((needed - stored) * int(np.prod(chunk, dtype=object)), int(np.prod(shape, dtype=object))) * itemsize
        what = f"in {needed} chunks of {chunk}, the file stores {stored} of them"
    elif layout == h5py.h5d.CONTIGUOUS and dcpl.get_external_count() == 0 and ds.get_storage_size() == 0:
        unwritten, what = int(np.prod(shape, dtype=object)) * itemsize, "and the file stores none of it"
    else:
        return None
    if unwritten <= limit:
        return None
    return (f"declares {shape} {ds.dtype} {what}: {unwritten} bytes never written (they would read as the fill value), "
            f"over the {limit}-byte limit for unwritten data (pass max_unwritten_bytes= to read them as written)")


def link_problem(parent: h5py.Group, name: str) -> str | None:
    """:func:`external_link` of a high-level group and a text name."""
    return external_link(parent.id, name.encode("utf-8"))


def foreign_storage(ds: h5py.Dataset) -> str | None:
    """:func:`stored_outside` of a high-level dataset."""
    return stored_outside(ds.id)


def int_attr(value: Any, path: str, demo: str | None, field: str) -> int:
    """An integer attribute value, checked (``@seed=nan`` or ``@num_samples="lots"`` are malformed)."""
    v = _scalar(value)
    if isinstance(v, np.ndarray) and v.size == 1:
        v = _scalar(v.reshape(()))
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (isinstance(v, float) and not v.is_integer()):
        raise MalformedDatasetError(path, f"must be an integer, got {value!r:.80}", demo, field)
    return int(v)


def text_value(value: Any, path: str, demo: str | None, field: str) -> str:
    """A string attribute as valid UTF-8 text (no lone surrogates), else malformed."""
    v = _scalar(value)
    try:
        text = v.decode("utf-8") if isinstance(v, bytes) else v
        if not isinstance(text, str):
            raise TypeError(f"not a string ({type(v).__name__})")
        text.encode("utf-8")
    except (UnicodeError, TypeError) as exc:
        raise MalformedDatasetError(path, f"not UTF-8 text ({exc})", demo, field) from exc
    return text


def parse_json(value: Any, path: str, demo: str | None, field: str) -> Any:
    """``json.loads`` of a string attribute, bounded in size and nesting; malformed on failure."""
    text = text_value(value, path, demo, field)
    if len(text) > MAX_JSON_BYTES:
        raise MalformedDatasetError(path, f"JSON of {len(text)} characters is over the {MAX_JSON_BYTES} limit", demo, field)
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise MalformedDatasetError(path, f"not valid JSON ({_short(exc, 120)})", demo, field) from exc

DQ_FORMAT = 1


class ClosingContext:
    """``with``-statement and garbage-collection behaviour shared by the reader and the writer:
    both call their own ``close()`` (safe to call twice) on exit and when collected."""

    def close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def __enter__(self):  # noqa: ANN204 - returns the subclass instance
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

DQ_FORMAT_ATTR = "dq_format"
COMPLETE_ATTR = "dq_complete"
JSON_ATTRS_ATTR = "dq_json_attrs"
# Demo attributes with a fixed meaning; never part of ``metadata``.
RESERVED_ATTRS = frozenset({"num_samples", "model_file", "seed", COMPLETE_ATTR, JSON_ATTRS_ATTR})
# Per-step datasets of a demo group besides obs/ and next_obs/ (all share the leading length).
STEP_FIELDS = ("actions", "states", "rewards", "dones", "executed_actions", "successes", "task_stages")

_DEMO_RE = re.compile(r"^demo_(\d+)$")


def demo_index(name: str) -> int | None:
    """The integer of ``demo_<int>``, or ``None`` when ``name`` is not a demo name."""
    m = _DEMO_RE.match(name)
    return int(m.group(1)) if m else None


def sort_demos(names: Iterable[str]) -> list[str]:
    """Demo names in robomimic's order, ``int(name[5:])`` (``demo_2`` before ``demo_10``).

    >>> sort_demos(["demo_10", "demo_2", "demo_1"])
    ['demo_1', 'demo_2', 'demo_10']
    """
    return sorted(names, key=lambda n: int(n[5:]))


def _scalar(value: Any) -> Any:
    """Numpy scalars as Python scalars; anything else unchanged."""
    return value.item() if isinstance(value, np.generic) else value


def encode_metadata(metadata: Mapping[str, Any]) -> tuple[dict[str, Any], list[str], list[str]]:
    """Encode per-episode metadata as HDF5 attribute values.

    Encoding (decoded back by :func:`decode_attrs`):

    * ``bool`` -> HDF5 bool (numpy ``bool_``), ``int`` fitting int64 -> int64, ``float`` -> float64,
      ``str`` -> variable-length UTF-8 string. Numpy scalars count as their Python type.
    * every other JSON value (``None``, lists, dicts, huge ints) -> ``json.dumps`` string, and the
      attribute's name is listed in the demo's ``@dq_json_attrs`` (a JSON list) so the reader
      knows to ``json.loads`` it. robosuite's ``ep_meta`` dict thus lands as a JSON string, as
      robosuite writes it.

    Returns ``(attrs, json_names, problems)``; keys that are reserved, not strings, or values that
    are not JSON-serialisable are reported in ``problems`` and left out.

    >>> attrs, js, probs = encode_metadata({"tier": "better", "sigma": 0.1, "ops": [1, 2]})
    >>> attrs["ops"], js, probs
    ('[1, 2]', ['ops'], [])
    """
    attrs: dict[str, Any] = {}
    json_names: list[str] = []
    problems: list[str] = []
    for key, raw in metadata.items():
        if not isinstance(key, str) or not key or key in (".", ".."):
            problems.append(f"metadata key {key!r} must be a non-empty string")
            continue
        if key in RESERVED_ATTRS or key.startswith("dq_"):
            problems.append(f"metadata key {key!r} is reserved (reserved: {sorted(RESERVED_ATTRS)}, 'dq_*')")
            continue
        value = _scalar(raw)
        if isinstance(value, bool):
            attrs[key] = np.bool_(value)
        elif isinstance(value, int) and -(2**63) <= value < 2**63:
            attrs[key] = np.int64(value)
        elif isinstance(value, float):
            attrs[key] = np.float64(value)
        elif isinstance(value, str):
            attrs[key] = value
        else:
            try:
                attrs[key] = json.dumps(value)
            except (TypeError, ValueError) as exc:
                problems.append(f"metadata[{key!r}] is not JSON-serialisable ({exc}); use plain JSON values (lists, not arrays)")
                continue
            json_names.append(key)
    return attrs, json_names, problems


def _decode_value(value: Any) -> Any:
    if isinstance(value, h5py.Empty):
        return None
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="replace")
    if isinstance(value, np.ndarray):
        return [_decode_value(v) for v in value.tolist()] if value.dtype.kind in "SO" else value.tolist()
    return _scalar(value)


def decode_attrs(attrs: h5py.AttributeManager | AttributeView, path: str, demo: str) -> dict[str, Any]:
    """Per-episode metadata of a demo group: every attribute except the reserved ones.

    Attributes named in ``@dq_json_attrs`` are JSON-decoded; the rest become Python scalars
    (strings stay strings, e.g. robosuite's ``ep_meta``). Raises :class:`MalformedDatasetError`
    on a JSON attribute that does not parse.
    """
    json_names: set[str] = set()
    with guard_h5(path, demo, "@" + JSON_ATTRS_ATTR):
        if JSON_ATTRS_ATTR in attrs:
            listed = parse_json(attrs[JSON_ATTRS_ATTR], path, demo, "@" + JSON_ATTRS_ATTR)
            if not isinstance(listed, list) or not all(isinstance(n, str) for n in listed):
                raise MalformedDatasetError(path, "must be a JSON list of attribute names", demo, "@" + JSON_ATTRS_ATTR)
            json_names = set(listed)
    out: dict[str, Any] = {}
    with guard_h5(path, demo):
        keys = [k if isinstance(k, str) else bytes(k).decode("utf-8", "replace") for k in attrs.keys()]
    for key in keys:
        if key in RESERVED_ATTRS:
            continue
        with guard_h5(path, demo, f"@{key}"):
            value = _decode_value(attrs[key])
            if key in json_names:
                value = parse_json(value, path, demo, "@" + key)
        out[key] = value
    return out


def open_group(parent: h5py.Group, name: str) -> h5py.Group | None:
    """``parent[name]`` if it is a group that opens; ``None`` for a dataset or a dangling entry.

    A link left by a write that was killed mid-flush can point at an object that is not on disk;
    HDF5 then fails to open it ("addr overflow").
    """
    try:
        obj = parent.get(name)
    except (KeyError, OSError, RuntimeError, ValueError):
        return None
    return obj if isinstance(obj, h5py.Group) else None


def is_finite(arr: np.ndarray) -> bool:
    """True unless a float/complex array holds NaN or Inf."""
    return arr.dtype.kind not in "fc" or bool(np.isfinite(arr).all())


def open_h5(path: str | Path, mode: str) -> h5py.File:
    """Open ``path`` with h5py, turning HDF5's errors into the dataset layer's typed errors.

    A lock held by another process -> :class:`DatasetLockedError`; a file that is not HDF5 or is
    truncated -> :class:`MalformedDatasetError`; a missing file stays ``FileNotFoundError`` and an
    existing one under mode ``"x"`` stays ``FileExistsError``.
    """
    try:
        return h5py.File(path, mode)
    except FileNotFoundError as exc:
        raise DatasetFileNotFoundError(f"{path}: no such dataset file") from exc
    except FileExistsError:
        raise
    except OSError as exc:
        msg = str(exc)
        if isinstance(exc, BlockingIOError) or "unable to lock file" in msg.lower():
            raise DatasetLockedError(
                f"{path}: the file is open for writing by another process (HDF5 lock: {msg}); "
                "close the other writer or wait for it to finish"
            ) from exc
        raise MalformedDatasetError(str(path), f"not a readable HDF5 file (truncated or corrupt?): {msg}") from exc

