"""The contract between the recording layer and the storage layer (a leaf module).

``dq_wrappers`` may import this module and nothing else of ``dq_datasets``: it defines the
episode record the recorder produces, the sink protocol storage backends implement, and the
typed errors every reader and writer raises.

Conventions (robomimic's HDF5 datasets): for an episode of ``T`` steps,
``obs[k][t]`` is the observation the agent saw before choosing ``actions[t]``; ``next_obs[k][t]``
is the observation after executing it; ``states[t]`` is the flattened MuJoCo state
``[time, qpos, qvel]`` at ``obs[t]``; ``rewards[t]`` and ``dones[t]`` belong to the transition
``t -> t+1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from dq_errors import DQError, InvalidArgument, NotFound, UnreadableInput

__all__ = [
    "TIMESTAMP_OBS",
    "EpisodeRecord",
    "EpisodeSink",
    "DatasetError",
    "MalformedDatasetError",
    "DatasetWriteError",
    "InvalidEpisodeError",
    "DatasetLockedError",
    "MissingFieldError",
    "DemoNotFoundError",
    "FilterKeyNotFoundError",
    "FilterKeyExistsError",
    "filter_key_name_problem",
    "DatasetFileNotFoundError",
    "DatasetClosedError",
    "ForeignStorageError",
    "LengthMismatchError",
    "OutputExistsError",
    "InvalidIndexError",
    "UnsupportedValueError",
    "ArgumentTypeError",
    "InvalidArgument",
]


class DatasetError(DQError):
    """Base class of every error the dataset layer raises (under the project root ``DQError``)."""


class MalformedDatasetError(DatasetError, UnreadableInput):
    """A file does not follow the layout it claims; the message names file, demo and field.

    Also an :class:`~dq_errors.UnreadableInput` (the CLI exits 2 on it)."""

    def __init__(
        self,
        path: str,
        message: str,
        demo: str | None = None,
        field: str | None = None,
        problems: list[str] | None = None,
    ):
        self.path, self.demo, self.field, self.message = str(path), demo, field, message
        # Every problem found, when a whole-file check (``validate()``) raises them at once.
        self.problems = list(problems) if problems is not None else [message]
        where = self.path
        if demo is not None:
            where += f", demo {demo!r}"
        if field is not None:
            where += f", field {field!r}"
        super().__init__(f"{where}: {message}")


class DatasetWriteError(DatasetError):
    """Writing a file failed inside libhdf5 (e.g. flushing a copy of a file whose metadata is
    damaged); the source is unchanged and the partial output removed. ``path`` names the file
    written to, ``field`` what was being written."""

    def __init__(self, path: str, message: str, field: str | None = None):
        self.path, self.field, self.message = str(path), field, message
        where = self.path if field is None else f"{self.path}, field {field!r}"
        super().__init__(f"{where}: {message}")


class InvalidEpisodeError(DatasetError, ValueError):
    """An episode handed to a writer is inconsistent (lengths, NaN, dtype); nothing was written.

    ``problems`` lists every problem found, so the caller can fix them all at once.
    """

    def __init__(self, problems: list[str], episode: str | None = None):
        self.problems, self.episode = list(problems), episode
        head = f"episode {episode!r}" if episode else "episode"
        super().__init__(f"{head} rejected, nothing written: " + "; ".join(problems))


class DatasetLockedError(DatasetError):
    """The file is open for writing by another process."""


class DemoNotFoundError(DatasetError, NotFound, KeyError):
    """A demo name that is not a finished demo of the file (also a ``KeyError``, for callers that catch that)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class FilterKeyNotFoundError(DatasetError, NotFound, KeyError):
    """A filter key (``mask/<name>``) or view column that does not exist (also a ``KeyError``)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class DatasetFileNotFoundError(DatasetError, UnreadableInput, FileNotFoundError):
    """The dataset file or folder does not exist (also a ``FileNotFoundError``, for callers that catch that)."""


class DatasetClosedError(DatasetError, ValueError):
    """A reader or writer used after ``close()`` (also a ``ValueError``, as the reader's was)."""


class OutputExistsError(DatasetError, FileExistsError):
    """The output (file, folder, filter key) exists and ``overwrite`` was not given (also a ``FileExistsError``)."""


class FilterKeyExistsError(OutputExistsError, InvalidArgument):
    """A filter key of that name exists and ``overwrite`` was not given (also a ``FileExistsError``)."""


def filter_key_name_problem(name: object) -> str | None:
    """What is wrong with ``name`` as a filter key name, in any backend (``None`` if nothing)."""
    if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
        return f"filter key name {name!r} must be a non-empty string without '/' (e.g. 'train')"
    return None


class InvalidIndexError(DatasetError, IndexError):
    """An index out of range for a dataset of samples (also an ``IndexError``)."""


class UnsupportedValueError(DatasetError, TypeError):
    """A value (e.g. an attribute dtype) the target format cannot carry (also a ``TypeError``)."""


class ArgumentTypeError(DatasetError, InvalidArgument, TypeError):
    """An argument of the wrong type (also a ``TypeError`` and a ``ValueError``, for callers that catch those)."""


class ForeignStorageError(MalformedDatasetError):
    """The file points outside itself (external link, external raw storage, virtual dataset, a
    symlink out of a LeRobot folder) and the caller did not allow it."""


class LengthMismatchError(MalformedDatasetError):
    """A demo's lengths disagree: a per-step array not as long as ``actions``, or
    ``@num_samples`` not its length (or negative)."""


class MissingFieldError(DatasetError, NotFound):
    """A well-formed file lacks an optional part an operation needs (e.g. ``states``, ``next_obs``).

    Unlike :class:`MalformedDatasetError` the file is valid; the message names file, demo and field.
    """

    def __init__(self, path: str, demo: str, field: str, message: str = "not in this file"):
        self.path, self.demo, self.field = str(path), demo, field
        super().__init__(f"{self.path}, demo {demo!r}, field {field!r}: {message}")


# The obs key of per-step times (s) where a source records them (LeRobot's ``timestamp`` column).
TIMESTAMP_OBS = "timestamp"


@dataclass
class EpisodeRecord:
    """One finished episode, as the recorder hands it to a sink.

    Arrays are per step (leading dimension ``T``). Optional parts are ``None`` when the source
    does not have them (e.g. no ``executed_actions`` without a noise wrapper).
    """

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    next_obs: dict[str, np.ndarray] | None = None
    states: np.ndarray | None = None
    executed_actions: np.ndarray | None = None
    successes: np.ndarray | None = None
    task_stages: np.ndarray | None = None
    model_file: str | None = None
    seed: int | None = None
    # Caller-given and recorder-given per-episode metadata (operator, tier, policy id, sigma,
    # wrapper spec, ...): JSON-serialisable values, stored as demo attributes.
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def num_samples(self) -> int:
        return int(np.asarray(self.actions).shape[0])

    @property
    def success(self) -> bool:
        """Episode success: any step reported success (robomimic keeps demos that reached it)."""
        if self.successes is None or len(self.successes) == 0:
            return bool(self.metadata.get("success", False))
        return bool(np.any(self.successes))


@runtime_checkable
class EpisodeSink(Protocol):
    """Where finished episodes go.

    ``add_episode`` returns the name the episode was stored under (e.g. ``demo_3``), or ``None``
    when the sink deliberately dropped it (a filtering sink such as ``dq_wrappers.SuccessOnly``
    keeps only some episodes); a sink that cannot store an episode raises instead.
    """

    def add_episode(self, episode: EpisodeRecord) -> str | None: ...

    def close(self) -> None: ...
