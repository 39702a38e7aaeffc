"""Read an ACT / ALOHA episode folder (:mod:`dq_datasets.act.layout`) through the reader protocol
(:mod:`dq_datasets.protocol`).

Each ``episode_<N>.hdf5`` is one demo, named ``episode_<N>``, in numeric order of ``N``. The
files are opened one at a time, read only, when a demo is asked for, and closed again; nothing
is loaded up front. Per demo:

* ``actions``: ``/action``; ``obs/qpos``, ``obs/qvel``, ``obs/effort``: ``/observations/*``;
  ``obs/base_action``: act-plus-plus's ``/base_action`` (the mobile base's command, kept apart
  from the arms' actions so ``actions`` stays the embodiment's columns);
* ``obs/<camera>_image``: ``/observations/images/<camera>`` as stored (uint8 frames), or decoded
  from JPEG (:mod:`dq_datasets.act.jpeg`; skipped, with a note, where OpenCV is absent);
* ``rewards`` zeros and ``dones`` on the last step (ACT records neither); metadata ``sim`` (the
  root attribute) and ``act_episode`` (``N``).

The embodiment is ALOHA's (:data:`dq_embodiment.aloha.ACT_ALOHA`, 50 Hz): the widths every file
is checked against come from it; a file whose widths, lengths or types do not fit raises
:class:`~dq_datasets.schema.MalformedDatasetError` naming the file, the demo and the HDF5 path.
Filter keys are kept beside the folder (:mod:`dq_datasets.filter_key_lists`), as for a LeRobot one.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dq_datasets.act import jpeg
from dq_datasets.act.layout import (
    ACTION, BASE_ACTION, COMPRESS_ATTR, COMPRESS_LEN, DEPTH_SUFFIX, EFFORT, IMAGES, QPOS, QVEL, SIM_ATTR,
    act_folder_identity, episode_files, image_key,
)
from dq_datasets.hdf5.layout import (
    MAX_ARRAY_BYTES, MAX_UNWRITTEN_BYTES, ClosingContext, as_dataset, as_group, foreign_storage, guard_h5, link_problem,
    never_written, open_h5,
)
from dq_datasets.filter_key_lists import read_lists
from dq_datasets.schema import (
    DatasetClosedError, DemoNotFoundError, EpisodeRecord, FilterKeyNotFoundError, MalformedDatasetError, MissingFieldError,
)
from dq_datasets.tasks import TaskDescriptor, UnknownTaskError
from dq_embodiment.aloha import ACT_ALOHA, ACT_STATE_KEY, BASE_ACTION_WIDTH, act_state_width
from dq_embodiment.schema import Embodiment

__all__ = ["ActReader"]

_SYNTHETIC = ("rewards", "dones")  # fields ACT does not record; made up as the LeRobot reader does


@dataclass(frozen=True)
class _Array:
    """One stored per-step array: its HDF5 path, stored shape and dtype; ``jpeg`` its row of
    ``/compress_len`` for a JPEG-compressed camera (``-1``: the file has no ``/compress_len``)."""

    node: str
    shape: tuple[int, ...]
    dtype: np.dtype
    jpeg: int | None = None


@dataclass(frozen=True)
class _Layout:
    """What one episode file holds (metadata only: no array is read to make it)."""

    length: int
    sim: bool | None
    arrays: dict[str, _Array]
    skipped: dict[str, str] = field(default_factory=dict)  # field -> why it is not read
    extra: tuple[str, ...] = ()  # stored datasets the layout does not name


class ActReader(ClosingContext):
    """Read-only, lazy access to an ACT / ALOHA episode folder with the reader protocol's interface."""

    def __init__(self, root: str | Path, *, robot: Embodiment = ACT_ALOHA) -> None:
        self.path = Path(root)
        files, self._ignored = episode_files(self.path)
        self._files = {f"episode_{n}": p for n, p in files.items()}
        self._index = {f"episode_{n}": n for n in files}
        self._robot = robot
        self._layouts: dict[str, _Layout] = {}
        self._masks = read_lists(self.path, list(self._files))
        self._notes: tuple[str, ...] | None = None
        self._closed = False

    # -- file level
    def _require_open(self) -> None:
        if self._closed:
            raise DatasetClosedError(f"{self.path}: reader is closed")

    def _file(self, demo: str) -> Path:
        self._require_open()
        try:
            return self._files[demo]
        except KeyError:
            raise DemoNotFoundError(f"{self.path}: no demo {demo!r} ({len(self._files)} episode files)") from None

    def identity(self) -> str:
        """The folder's version (:func:`~dq_datasets.act.layout.act_folder_identity`)."""
        return act_folder_identity(self.path)

    def demos(self) -> list[str]:
        self._require_open()
        return list(self._files)

    def incomplete_demos(self) -> list[str]:
        return []

    def episode_index(self, demo: str) -> int:
        """``N`` of ``demo``'s file ``episode_<N>.hdf5``."""
        self._file(demo)
        return self._index[demo]

    def __len__(self) -> int:
        return len(self._files)

    def __iter__(self) -> Iterator[str]:
        return iter(self.demos())

    def __contains__(self, demo: object) -> bool:
        return demo in self._files

    @property
    def env_args(self) -> dict[str, Any] | None:
        """No simulator to rebuild: the env is unknown; ``control_freq`` is the embodiment's rate."""
        return {"env_name": None, "env_version": None, "type": None,
                "env_kwargs": {"control_freq": self._robot.rate_hz, "robots": ["aloha"]},
                "act": {"source": str(self.path)}}

    @property
    def task(self) -> TaskDescriptor:
        raise UnknownTaskError(f"{self.path}: an ACT episode folder records no task DQ knows; pass task=")

    @property
    def robot(self) -> Embodiment:
        return self._robot

    @property
    def notes(self) -> tuple[str, ...]:
        """What reading the folder noted: files not read, cameras skipped or decoded, fields made
        up; from the first episode file that reads."""
        if self._notes is None:
            notes = []
            if self._ignored:
                notes.append(f"{', '.join(self._ignored)}: not named episode_<N>.hdf5, not read")
            for demo in self._files:
                try:
                    lay = self._layout(demo)
                except MalformedDatasetError:
                    continue
                name = self._files[demo].name
                notes += [f"{name}: {why}" for why in lay.skipped.values()]
                jpegs = [f for f, a in lay.arrays.items() if a.jpeg is not None]
                if jpegs:
                    notes.append(f"{', '.join(jpegs)}: decoded from JPEG with {jpeg.DECODER} (lossy)")
                if "obs/base_action" in lay.arrays:
                    notes.append("base_action: read as obs/base_action (the mobile base's command); actions are the arms' columns")
                if lay.extra:
                    notes.append(f"{name}: {', '.join(lay.extra)}: not part of the ACT layout, not read")
                break
            notes.append("rewards and dones: ACT records neither (rewards zeros, done on the last step)")
            self._notes = tuple(notes)
        return self._notes

    def filter_keys(self) -> list[str]:
        """The filter keys kept beside the folder (sorted)."""
        self._require_open()
        return sorted(self._masks)

    def mask(self, name: str) -> list[str]:
        self._require_open()
        if name not in self._masks:
            raise FilterKeyNotFoundError(f"{self.path}: no filter key {name!r}; filter keys: {self.filter_keys()}")
        return list(self._masks[name])

    # -- one episode file
    def _node(self, f: Any, node: str, path: Path, demo: str) -> Any | None:
        """The object at ``node`` (``observations/qpos``), ``None`` where it is absent; an external
        link on the way is refused."""
        obj = f
        parts = node.split("/")
        for i, part in enumerate(parts):
            grp = as_group(obj, path, demo, "/" + "/".join(parts[:i]))
            if part not in grp:
                return None
            why = link_problem(grp, part)
            if why is not None:
                raise MalformedDatasetError(str(path), f"{why}: refused", demo, "/" + "/".join(parts[: i + 1]))
            obj = grp[part]
        return obj

    def _dataset(self, f: Any, node: str, path: Path, demo: str) -> Any | None:
        obj = self._node(f, node, path, demo)
        if obj is None:
            return None
        where = "/" + node
        ds = as_dataset(obj, path, demo, where)
        why = foreign_storage(ds) or never_written(ds.id, MAX_UNWRITTEN_BYTES)
        if why is not None:
            raise MalformedDatasetError(str(path), f"{why}: refused", demo, where)
        size = int(np.prod(ds.shape, dtype=object)) * ds.dtype.itemsize if ds.shape is not None else 0
        if size > MAX_ARRAY_BYTES:
            raise MalformedDatasetError(str(path), f"declares {ds.shape} {ds.dtype}: {size} bytes, over the "
                                        f"{MAX_ARRAY_BYTES}-byte limit", demo, where)
        return ds

    def _present(self, f: Any, node: str, path: Path, demo: str) -> Any:
        """:meth:`_dataset` of a node that must be there."""
        ds = self._dataset(f, node, path, demo)
        if ds is None:
            raise MalformedDatasetError(str(path), "missing (a dangling link?)", demo, "/" + node)
        return ds

    def _vector(self, f: Any, node: str, width: int, path: Path, demo: str, required: bool) -> _Array | None:
        ds = self._dataset(f, node, path, demo)
        if ds is None:
            if required:
                raise MalformedDatasetError(str(path), f"missing: an ACT episode file has /{node} (T, {width})", demo, "/" + node)
            return None
        shape = tuple(int(n) for n in ds.shape or ())
        if len(shape) != 2 or shape[1] != width or ds.dtype.kind not in "fiu":
            raise MalformedDatasetError(str(path), f"{ds.dtype}{list(shape)}: {self._robot.name} needs (T, {width}) numbers "
                                        f"({self._robot.source})", demo, "/" + node)
        return _Array(node, shape, ds.dtype)

    def _layout(self, demo: str) -> _Layout:
        if demo in self._layouts:
            return self._layouts[demo]
        path = self._file(demo)
        with guard_h5(path, demo), open_h5(path, "r") as f:
            lay = self._scan(f, path, demo)
        self._layouts[demo] = lay
        return lay

    def _scan(self, f: Any, path: Path, demo: str) -> _Layout:
        width, state = self._robot.action_dim, act_state_width(self._robot)
        arrays: dict[str, _Array] = {"actions": self._vector(f, ACTION, width, path, demo, True)}  # type: ignore[dict-item]
        arrays[f"obs/{ACT_STATE_KEY}"] = self._vector(f, QPOS, state, path, demo, True)  # type: ignore[assignment]
        for node, w in ((QVEL, state), (EFFORT, state), (BASE_ACTION, BASE_ACTION_WIDTH)):
            a = self._vector(f, node, w, path, demo, False)
            if a is not None:
                arrays[f"obs/{node.rsplit('/', 1)[-1]}"] = a
        n = arrays["actions"].shape[0]
        if n == 0:
            raise MalformedDatasetError(str(path), "empty episode (0 steps)", demo, "/" + ACTION)
        sim = self._flag(f, SIM_ATTR, path, demo)
        skipped: dict[str, str] = {}
        arrays.update(self._cameras(f, path, demo, n, bool(self._flag(f, COMPRESS_ATTR, path, demo)), skipped))
        for a in arrays.values():
            if a.shape[0] != n:
                raise MalformedDatasetError(str(path), f"{a.shape[0]} steps, /{ACTION} has {n}", demo, "/" + a.node)
        known = {ACTION, BASE_ACTION, COMPRESS_LEN, "observations"}
        extra = [k for k in f.keys() if k not in known]
        obs = self._node(f, "observations", path, demo)
        extra += [f"observations/{k}" for k in as_group(obs, path, demo, "/observations").keys()
                  if f"observations/{k}" not in (QPOS, QVEL, EFFORT, IMAGES)]
        return _Layout(n, sim, dict(sorted(arrays.items())), skipped, tuple(sorted(extra)))

    def _flag(self, f: Any, name: str, path: Path, demo: str) -> bool | None:
        if name not in f.attrs:
            return None
        value = np.asarray(f.attrs[name])
        if value.size != 1 or value.dtype.kind not in "biu" or value.item() not in (0, 1):
            raise MalformedDatasetError(str(path), f"must be a boolean, got {f.attrs[name]!r:.80}", demo, f"@{name}")
        return bool(value.item())

    def _cameras(self, f: Any, path: Path, demo: str, n: int, compressed: bool, skipped: dict[str, str]) -> dict[str, _Array]:
        grp = self._node(f, IMAGES, path, demo)
        if grp is None:
            return {}
        grp = as_group(grp, path, demo, "/" + IMAGES)
        lens = self._dataset(f, COMPRESS_LEN, path, demo)
        out: dict[str, _Array] = {}
        row = 0
        for cam in grp.keys():  # key order: act-plus-plus's /compress_len rows follow it
            node = f"{IMAGES}/{cam}"
            ds = self._present(f, node, path, demo)
            key = f"obs/{image_key(cam)}"
            shape = tuple(int(s) for s in ds.shape or ())
            if len(shape) == 2 and ds.dtype == np.uint8 and not cam.endswith(DEPTH_SUFFIX):  # padded JPEG rows
                if lens is not None and (lens.ndim != 2 or lens.shape[1] != n or lens.dtype.kind not in "fiu"):
                    raise MalformedDatasetError(str(path), f"{lens.dtype}{list(lens.shape)}: needs (cameras, {n}) frame lengths",
                                                demo, "/" + COMPRESS_LEN)
                if lens is not None and row >= lens.shape[0]:
                    raise MalformedDatasetError(str(path), f"{lens.shape[0]} rows, fewer than the JPEG cameras", demo,
                                                "/" + COMPRESS_LEN)
                if jpeg.decoder_available():
                    out[key] = _Array(node, shape, ds.dtype, jpeg=row if lens is not None else -1)
                else:
                    skipped[key] = f"{key}: skipped: JPEG-compressed and OpenCV (cv2) is not installed to decode it"
                row += 1
            elif len(shape) in (3, 4) and ds.dtype.kind == "u":
                out[key] = _Array(node, shape, ds.dtype)
            else:
                why = " (the file says compress, the camera is not JPEG rows)" if compressed else ""
                raise MalformedDatasetError(str(path), f"{ds.dtype}{list(shape)}: camera frames are (T, H, W[, C]) unsigned "
                                            f"integers or (T, bytes) uint8 JPEG rows{why}", demo, "/" + node)
        return out

    def _read(self, f: Any, path: Path, demo: str, a: _Array, steps: slice = slice(None)) -> np.ndarray:
        """Steps ``steps`` of stored array ``a`` (JPEG frames decoded)."""
        ds = self._present(f, a.node, path, demo)
        if tuple(ds.shape) != a.shape or ds.dtype != a.dtype:
            raise MalformedDatasetError(str(path), "changed while the reader was open", demo, "/" + a.node)
        data = np.asarray(ds[()] if steps == slice(None) else ds[steps])
        if a.jpeg is None:
            return data
        lens = None if a.jpeg < 0 else np.asarray(self._present(f, COMPRESS_LEN, path, demo)[a.jpeg, steps])
        return jpeg.decode_frames(data, lens, path, demo, "/" + a.node)

    def _arrays(self, demo: str, fields: Iterable[str]) -> dict[str, np.ndarray]:
        """``fields`` of ``demo``, read in one opening of its file."""
        lay, path = self._layout(demo), self._file(demo)
        fields = list(fields)
        out: dict[str, np.ndarray] = {}
        stored = [x for x in fields if x in lay.arrays]
        missing = [x for x in fields if x not in lay.arrays and x not in _SYNTHETIC]
        if missing:
            raise MissingFieldError(str(path), demo, missing[0], f"not in this demo; it has {self.fields(demo)}")
        if stored:
            with guard_h5(path, demo), open_h5(path, "r") as f:
                for x in stored:
                    with guard_h5(path, demo, "/" + lay.arrays[x].node):
                        out[x] = self._read(f, path, demo, lay.arrays[x])
        n = lay.length
        if "rewards" in fields:
            out["rewards"] = np.zeros(n)
        if "dones" in fields:
            out["dones"] = (np.arange(n) == n - 1).astype(np.int64)
        return {x: out[x] for x in fields}

    # -- per demo
    def num_samples(self, demo: str, *, check: bool = True) -> int:
        return self._layout(demo).length

    def check(self, demo: str) -> int:
        return self._layout(demo).length

    def metadata(self, demo: str) -> dict[str, Any]:
        lay = self._layout(demo)
        return {"act_episode": self._index[demo], **({} if lay.sim is None else {"sim": lay.sim})}

    def seed(self, demo: str) -> int | None:
        self._file(demo)
        return None

    def model_file(self, demo: str) -> str | None:
        self._file(demo)
        return None

    def fields(self, demo: str) -> list[str]:
        return sorted([*self._layout(demo).arrays, *_SYNTHETIC])

    def obs_keys(self, demo: str, group: str = "obs") -> list[str]:
        lay = self._layout(demo)
        return sorted(k[4:] for k in lay.arrays if k.startswith("obs/")) if group == "obs" else []

    def has(self, demo: str, field: str) -> bool:
        return field in self.fields(demo)

    def shape(self, demo: str, field: str) -> tuple[int, ...]:
        lay = self._layout(demo)
        if field in _SYNTHETIC:
            return (lay.length,)
        if field not in lay.arrays:
            raise MissingFieldError(str(self._file(demo)), demo, field, f"not in this demo; it has {self.fields(demo)}")
        a = lay.arrays[field]
        if a.jpeg is None:
            return a.shape
        path = self._file(demo)
        with guard_h5(path, demo, "/" + a.node), open_h5(path, "r") as f:
            first = self._read(f, path, demo, a, slice(0, 1))
        return (a.shape[0], *first.shape[1:])

    def array(self, demo: str, field: str) -> np.ndarray:
        return self._arrays(demo, [field])[field]

    def episode(self, demo: str, keys: Iterable[str] | None = None) -> EpisodeRecord:
        """``demo`` read in one opening of its file (``keys``: the obs keys to load; all by default)."""
        names = self.obs_keys(demo) if keys is None else list(keys)
        arrays = self._arrays(demo, ["actions", *_SYNTHETIC, *(f"obs/{k}" for k in names)])
        return EpisodeRecord(obs={k: arrays[f"obs/{k}"] for k in names}, actions=arrays["actions"], rewards=arrays["rewards"],
                             dones=arrays["dones"], metadata=self.metadata(demo))

    def episodes(self, demos: Iterable[str] | None = None, keys: Iterable[str] | None = None) -> Iterator[EpisodeRecord]:
        keys = None if keys is None else list(keys)
        for demo in self.demos() if demos is None else demos:
            yield self.episode(demo, keys)

    # -- lifecycle
    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        self._closed = True

    def __repr__(self) -> str:
        return f"ActReader({str(self.path)!r}, {'closed' if self._closed else f'{len(self)} demos'})"
