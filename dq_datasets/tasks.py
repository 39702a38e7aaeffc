"""Task descriptors: what the dataset layer must know about a task to read its arrays right.

A robomimic file says which task it holds in ``/data@env_args`` (``env_name``, ``env_version``,
``env_kwargs``); it does not say how robosuite laid out the ``object`` observation, where the
object is placed at reset, or which box the task's motion spans. :func:`task_descriptor` reads
the file's ``env_args`` and looks the task up in :data:`KNOWN_TASKS`, one descriptor per task
and ``object`` layout built from the suite's task table (:data:`dq_embodiment.tasks.SUITE_TASKS`,
which ``dq_envs`` reads too; a test checks its numbers against the simulator). A file of a task
or robosuite version that is not in the table raises :class:`UnknownTaskError` instead of being
read with the wrong layout.

>>> t = task_descriptor({"env_name": "NutAssemblySquare", "env_version": "1.5.2", "env_kwargs": {}})
>>> t.object_slice("object_pos"), t.control_freq
(slice(7, 10, None), 20.0)
>>> task_descriptor({"env_name": "NutAssemblySquare", "env_version": "1.4.1"}).object_slice("object_pos")
slice(0, 3, None)
"""

from __future__ import annotations

import numbers
import re
from dataclasses import dataclass, replace
from typing import Any

from dq_datasets.schema import DatasetError, MalformedDatasetError
from dq_embodiment.tasks import SUITE_TASKS, Box
from dq_errors import InvalidArgument, NotFound

__all__ = ["Box", "TaskDescriptor", "KNOWN_TASKS", "UnknownTaskError", "task_descriptor", "declared_control_freq", "checked_control_freq",
           "DEFAULT_CONTROL_FREQ", "MIN_CONTROL_FREQ", "MAX_CONTROL_FREQ"]

# robosuite's default control frequency (the suite and robomimic's datasets use it).
DEFAULT_CONTROL_FREQ = 20.0
# The control rates a file may declare (Hz): beyond them the metrics' time steps under- or overflow
# (jerk divides by dt**3) and no robot runs there.
MIN_CONTROL_FREQ, MAX_CONTROL_FREQ = 1e-3, 1e5


class UnknownTaskError(DatasetError, NotFound):
    """The file's task (or its robosuite version's ``object`` layout) is not known to DQ.

    Pass a :class:`TaskDescriptor` explicitly (``task=``) to read such a file.
    """


@dataclass(frozen=True)
class TaskDescriptor:
    """The per-task facts the dataset layer needs (all in robosuite's world frame, metres).

    Attributes:
        env_name: robosuite environment class (``env_args["env_name"]``).
        object_layout: ``(field, start, stop)`` triples naming the columns of ``obs["object"]``;
            ``object_pos`` is the manipulated object's position.
        object_dim: width of ``obs["object"]``.
        placement_x, placement_y: range the object's start position is sampled from (``None``
            where robosuite samples it relative to a moving reference).
        workspace: ``((xlo, xhi), (ylo, yhi), (zlo, zhi))`` box the task's motion spans, or
            ``None`` where DQ has not measured one.
        control_freq: Hz (``env_kwargs["control_freq"]`` when the file gives it).
        robot: the robosuite robot the task is recorded with when ``env_kwargs`` names none
            (see :func:`dq_datasets.robots.robot_descriptor`).
        robot_base: world position of robot 0's base (m), or ``None`` where unknown.
        default_horizon: steps of a rollout of this task (robomimic's PH rollout horizon).
        target_xy: world xy where the object must end up (Square: the square peg), or ``None``
            where the goal is not one fixed point (Lift lifts in place, Can has a bin region).
    """

    env_name: str
    object_layout: tuple[tuple[str, int, int], ...]
    object_dim: int
    placement_x: tuple[float, float] | None
    placement_y: tuple[float, float] | None
    workspace: Box | None
    control_freq: float = DEFAULT_CONTROL_FREQ
    robot: str = "Panda"
    robot_base: tuple[float, float, float] | None = None
    default_horizon: int = 400
    target_xy: tuple[float, float] | None = None

    def object_slice(self, field: str) -> slice:
        """Columns of ``obs["object"]`` holding ``field`` (e.g. ``"object_pos"``)."""
        for name, start, stop in self.object_layout:
            if name == field:
                return slice(start, stop)
        raise UnknownTaskError(
            f"task {self.env_name}: no object field {field!r}; fields: {[n for n, _, _ in self.object_layout]}"
        )

    def placement(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``(x_range, y_range)`` of the object's start placement; raises where unknown."""
        if self.placement_x is None or self.placement_y is None:
            raise UnknownTaskError(f"task {self.env_name}: no fixed object placement range known; pass x_range/y_range")
        return self.placement_x, self.placement_y

    def workspace_box(self) -> Box:
        """The workspace box; raises where DQ has none for this task."""
        if self.workspace is None:
            raise UnknownTaskError(f"task {self.env_name}: no workspace box known; pass workspace=")
        return self.workspace


# (env_name, robosuite >= 1.5) -> descriptor, from the suite's task table.
KNOWN_TASKS: dict[tuple[str, bool], TaskDescriptor] = {
    (t.robosuite_env, new): TaskDescriptor(
        t.robosuite_env, t.layout(new), t.object_dim, t.placement_x, t.placement_y, t.workspace,
        control_freq=float(t.control_freq), robot=t.robot, robot_base=t.robot_base,
        default_horizon=t.default_horizon, target_xy=t.target_xy,
    )
    for new in (True, False) for t in SUITE_TASKS.values()
}

_VERSION = re.compile(r"^(\d+)\.(\d+)")


def _is_new_layout(version: Any, where: str) -> bool:
    m = _VERSION.match(version) if isinstance(version, str) else None
    if m is None:
        raise UnknownTaskError(
            f"{where}: env_args has no usable env_version ({version!r}); the object layout depends on "
            "the robosuite version: pass task= (a dq_datasets.tasks.TaskDescriptor)"
        )
    return (int(m.group(1)), int(m.group(2))) >= (1, 5)


def task_descriptor(env_args: dict[str, Any] | None, *, source: str = "dataset") -> TaskDescriptor:
    """The :class:`TaskDescriptor` of a file with robomimic ``env_args`` (``source`` names it in errors).

    ``control_freq`` comes from ``env_kwargs["control_freq"]`` when present (checked: a positive
    number), else robosuite's default of 20 Hz. Raises :class:`UnknownTaskError` for a missing
    ``env_args``, an unknown task or a missing robosuite version.
    """
    if not isinstance(env_args, dict):
        raise UnknownTaskError(f"{source}: no @env_args, so the task is unknown; pass task=")
    name = env_args.get("env_name")
    if not isinstance(name, str) or not any(k[0] == name for k in KNOWN_TASKS):
        known = sorted({k[0] for k in KNOWN_TASKS})
        raise UnknownTaskError(f"{source}: task {name!r} is not one DQ knows ({known}); pass task=")
    desc = KNOWN_TASKS[(name, _is_new_layout(env_args.get("env_version"), source))]
    freq = declared_control_freq(env_args, source=source)
    return desc if freq is None else replace(desc, control_freq=freq)


def is_control_freq(value: Any) -> bool:
    """Whether ``value`` is a number of Hz in [:data:`MIN_CONTROL_FREQ`, :data:`MAX_CONTROL_FREQ`] (NaN is not)."""
    return not isinstance(value, bool) and isinstance(value, numbers.Real) and MIN_CONTROL_FREQ <= float(value) <= MAX_CONTROL_FREQ


def checked_control_freq(value: Any, what: str = "control_freq") -> float:
    """``value`` as a control rate in Hz; :class:`~dq_errors.InvalidArgument` naming ``what`` if it is not one
    (a caller's argument: a file's declared rate is :func:`declared_control_freq`'s).

    >>> checked_control_freq(20)
    20.0
    """
    if not is_control_freq(value):
        raise InvalidArgument(f"{what} must be a number of Hz in [{MIN_CONTROL_FREQ:g}, {MAX_CONTROL_FREQ:g}], got {value!r}")
    return float(value)


def declared_control_freq(env_args: dict[str, Any] | None, *, source: str = "dataset") -> float | None:
    """``env_kwargs["control_freq"]`` of ``env_args`` (Hz), whether or not DQ knows the task;
    ``None`` where it gives none. A value that is not a control rate raises
    :class:`MalformedDatasetError`.

    >>> declared_control_freq({"env_name": None, "env_kwargs": {"control_freq": 10}})
    10.0
    """
    kwargs = env_args.get("env_kwargs") if isinstance(env_args, dict) else None
    freq = kwargs.get("control_freq") if isinstance(kwargs, dict) else None
    if freq is None:
        return None
    if not is_control_freq(freq):
        raise MalformedDatasetError(source, f"control_freq {freq!r} is not a number of Hz in [{MIN_CONTROL_FREQ:g}, "
                                    f"{MAX_CONTROL_FREQ:g}] (a robot's control rate)", field="@env_args")
    return float(freq)
