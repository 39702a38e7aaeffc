"""DQ's sidecar: what a robomimic file holds and LeRobot v3.0 has no field for, under ``meta/dq/``.

LeRobot ignores these files (it reads ``meta/info.json``, ``stats.json``, ``tasks.parquet``,
``meta/episodes/`` and ``data/``), and they travel with the dataset folder. Nothing is added
to ``info.json``: LeRobot >= 0.6 drops unknown top-level keys when it rewrites that file.

``meta/dq/sidecar.json``
    ``format``/``version``; ``env_args`` (``/data@env_args`` exactly as stored, a string);
    ``data_attrs`` (every other ``/data`` attribute, type-tagged by :func:`encode_attr`);
    ``masks`` (filter key -> episode indices, in stored order); ``episodes`` (per episode: demo
    name, seed, metadata, model file number, which optional fields it lacks); ``layout`` (which
    obs key fills which slice of ``observation.state``, dtypes, image keys); ``steps`` (the
    columns of the per-step sidecar files: name -> shape, dtype); ``last_next_obs`` (key ->
    shape, dtype).
``meta/dq/steps/chunk-XXX/file-YYY.parquet``
    Per-step arrays beside ``data/`` (same chunk/file numbers, same episodes): one row per
    episode (``episode_index``), one ``large_binary`` column per array holding its raw bytes
    (C order; dtype and per-step shape in ``steps``): ``states``, ``executed_actions``,
    ``successes``, ``task_stages``, ``obs/<key>`` for obs keys not in a LeRobot feature (or whose
    LeRobot copy is rounded, ``float32``), ``actions``/``rewards`` when rounded.
``meta/dq/next_obs/episode-XXXXXX.parquet``
    Only for an episode whose ``next_obs[t] != obs[t+1]``: its whole ``next_obs``.
``meta/dq/last_next_obs.parquet``
    One row per episode: the last ``next_obs`` of every key (the rest is ``obs`` shifted by one).
``meta/dq/model_files.parquet``
    The distinct ``@model_file`` XML strings (``model_file``), numbered by row.
"""

from __future__ import annotations

import base64
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dq_datasets.schema import MalformedDatasetError, UnsupportedValueError, filter_key_name_problem
from dq_datasets.hdf5.layout import MAX_JSON_BYTES
from dq_datasets.lerobot.layout import inside

__all__ = [
    "SIDECAR_DIR",
    "SIDECAR_JSON",
    "STEPS_PATH",
    "LAST_NEXT_OBS_PATH",
    "MODEL_FILES_PATH",
    "FORMAT",
    "VERSION",
    "Sidecar",
    "encode_attr",
    "decode_attr",
    "write_sidecar",
    "read_sidecar",
    "write_strings",
    "read_strings",
]

SIDECAR_DIR = "meta/dq"
SIDECAR_JSON = SIDECAR_DIR + "/sidecar.json"
STEPS_PATH = SIDECAR_DIR + "/steps/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
LAST_NEXT_OBS_PATH = SIDECAR_DIR + "/last_next_obs.parquet"
MODEL_FILES_PATH = SIDECAR_DIR + "/model_files.parquet"
FORMAT = "dq.lerobot-sidecar"
VERSION = 1


@dataclass
class Sidecar:
    """Contents of ``meta/dq/sidecar.json`` (see the module docstring)."""

    env_args: str | None = None
    data_attrs: dict[str, Any] = field(default_factory=dict)
    masks: dict[str, list[int]] = field(default_factory=dict)
    episodes: list[dict[str, Any]] = field(default_factory=list)
    layout: dict[str, Any] = field(default_factory=dict)
    steps: dict[str, dict[str, Any]] = field(default_factory=dict)
    last_next_obs: dict[str, dict[str, Any]] = field(default_factory=dict)
    source: str | None = None
    format: str = FORMAT
    version: int = VERSION

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str, where: str) -> Sidecar:
        """Parse ``sidecar.json``; :class:`MalformedDatasetError` when it is not DQ's sidecar v1."""
        try:
            raw = json.loads(text)
        except (ValueError, RecursionError) as exc:
            raise MalformedDatasetError(where, f"not valid JSON ({str(exc)[:200]})", field=SIDECAR_JSON) from exc
        if not isinstance(raw, dict) or raw.get("format") != FORMAT:
            raise MalformedDatasetError(where, f"not a DQ sidecar (format != {FORMAT!r})", field=SIDECAR_JSON)
        if raw.get("version") != VERSION:
            raise MalformedDatasetError(
                where, f"sidecar version {raw.get('version')!r}; this DQ reads version {VERSION}", field=SIDECAR_JSON
            )
        known = set(cls.__dataclass_fields__)
        try:
            car = cls(**{k: v for k, v in raw.items() if k in known})
        except TypeError as exc:
            raise MalformedDatasetError(where, f"bad sidecar ({exc})", field=SIDECAR_JSON) from exc
        _check_masks(car, where)
        return car


def _check_masks(car: Sidecar, where: str) -> None:
    # The filter keys come from the file: a bad name or index is the file's fault, said as such.
    field_name = f"{SIDECAR_JSON}:masks"
    if not isinstance(car.masks, dict) or not isinstance(car.episodes, list):
        raise MalformedDatasetError(where, "masks must map filter key names to episode indices", field=field_name)
    for name, indices in car.masks.items():
        problem = filter_key_name_problem(name)
        if problem is not None:
            raise MalformedDatasetError(where, problem, field=field_name)
        if not isinstance(indices, list) or not all(
            isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in indices
        ):
            raise MalformedDatasetError(where, f"filter key {name!r}: indices must be episode indices (ints >= 0)",
                                        field=field_name)
        if len(set(indices)) != len(indices):
            raise MalformedDatasetError(where, f"filter key {name!r} lists an episode twice", field=field_name)


def encode_attr(value: Any) -> dict[str, Any]:
    """A JSON form of an HDF5 attribute value that :func:`decode_attr` turns back into the same dtype.

    >>> decode_attr(encode_attr(np.int64(3))), decode_attr(encode_attr("x"))
    (3, 'x')
    >>> decode_attr(encode_attr(np.array([1.5, 2.0], dtype=np.float32))).dtype
    dtype('float32')
    """
    if isinstance(value, str):
        return {"kind": "str", "value": value}
    if isinstance(value, bytes):
        return {"kind": "bytes", "value": base64.b64encode(value).decode("ascii")}
    arr = np.asarray(value)
    if arr.dtype.kind in "SO":
        items = [v.decode("utf-8", "surrogateescape") if isinstance(v, bytes) else str(v) for v in arr.reshape(-1).tolist()]
        return {"kind": "strings", "dtype": arr.dtype.str, "shape": list(arr.shape), "value": items}
    if arr.dtype.kind not in "biuf":
        raise UnsupportedValueError(f"attribute of dtype {arr.dtype} is not supported")
    return {"kind": "array" if arr.ndim else "scalar", "dtype": arr.dtype.str, "shape": list(arr.shape), "value": arr.tolist()}


def decode_attr(enc: dict[str, Any]) -> Any:
    """Inverse of :func:`encode_attr` (numpy scalars/arrays of the original dtype, or ``str``)."""
    kind = enc["kind"]
    if kind == "str":
        return enc["value"]
    if kind == "bytes":
        return base64.b64decode(enc["value"])
    if kind == "strings":
        dt = np.dtype(enc["dtype"])
        vals = [v.encode("utf-8", "surrogateescape") for v in enc["value"]] if dt.kind == "S" else enc["value"]
        return np.array(vals, dtype=dt if dt.kind == "S" else object).reshape(enc["shape"])
    arr = np.array(enc["value"], dtype=np.dtype(enc["dtype"])).reshape(enc["shape"])
    return arr[()] if kind == "scalar" else arr


def write_sidecar(root: Path, sidecar: Sidecar) -> None:
    """Write ``meta/dq/sidecar.json`` under ``root``."""
    path = root / SIDECAR_JSON
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(sidecar.to_json(), encoding="utf-8")


def read_sidecar(root: Path) -> Sidecar | None:
    """The sidecar of the dataset at ``root``, or ``None`` when it has none (written by LeRobot)."""
    path = inside(root, root / SIDECAR_JSON, SIDECAR_JSON)
    if not path.is_file():
        return None
    if path.stat().st_size > MAX_JSON_BYTES:
        raise MalformedDatasetError(str(root), f"over the {MAX_JSON_BYTES}-byte limit", field=SIDECAR_JSON)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise MalformedDatasetError(str(root), f"not UTF-8 ({exc})", field=SIDECAR_JSON) from exc
    return Sidecar.from_json(text, str(root))


def write_strings(path: Path, name: str, values: list[str]) -> None:
    """A one-column parquet file of strings (zstd; model XML compresses about 10x)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table({name: pa.array(values, pa.large_string())}), path, compression="zstd")


def read_strings(path: Path, name: str, root: Path) -> list[str]:
    """Read back :func:`write_strings`; :class:`MalformedDatasetError` if missing or unreadable."""
    inside(root, path, str(path))
    try:
        return [str(v) for v in pq.read_table(path, columns=[name]).column(name).to_pylist()]
    except (OSError, KeyError, pa.ArrowException) as exc:
        raise MalformedDatasetError(str(root), f"unreadable sidecar file ({exc})", field=str(path.relative_to(root))) from exc
