"""Per-episode metrics of one episode (:func:`episode_metrics`) and of a dataset as a table
(:func:`metrics_table`), with the seed reference of every column in :data:`COLUMNS`.

A metric that cannot be computed for an episode (missing key, zero length, NaN/Inf in the
arrays it needs) is ``NaN`` for that episode, with the reason in the ``reasons`` column; every
other metric and episode is computed as usual.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import pandas as pd

from dq_datasets.metrics import kinematics as kin
from dq_datasets.metrics import smoothness as sm
from dq_datasets.metrics._checks import MetricInputError
from dq_datasets.metrics.coverage import nut_start_xy
from dq_datasets.metrics.diversity import grasp_orientation
from dq_datasets.metrics.success import RUBRIC_KEEP, episode_success, rubric_score
from dq_datasets.robots import EEF_POS, JOINT_VEL, RobotDescriptor
from dq_datasets.schema import EpisodeRecord
from dq_datasets.tasks import DEFAULT_CONTROL_FREQ, TaskDescriptor

__all__ = [
    "COLUMNS", "Column", "episode_metrics", "metrics_table", "add_smooth_ranked", "split_reasons", "quality_flags",
]


@dataclass(frozen=True)
class Column:
    unit: str
    meaning: str
    source: str


COLUMNS: dict[str, Column] = {
    "length": Column("steps", "trajectory length T", "the curation study sec. 3.1"),
    "duration_s": Column("s", "T / control_freq", "the quality-metrics article Gate 2"),
    "success": Column("0/1", "any step succeeded", "the quality-metrics article Task Success Rate"),
    "rubric": Column("0-4", "max of per-step task_stages", "the quality-metrics article partial-credit rubric"),
    "smooth_action": Column("action units", "mean ||a_{t+1} - a_t|| over 7 dims", "the curation study eq. 4"),
    "smooth_pos": Column("action units", "eq. 4 on a[:, 0:3]", "the curation study eq. 5"),
    "smooth_ori_rad": Column("rad", "mean geodesic distance of consecutive a[:, 3:6] rotations", "the curation study eq. 6"),
    "gripper_transitions": Column("count", "sign changes of a[:, 6]", "the curation study eq. 7"),
    "smooth_ranked": Column("rank sum", "r_pos + r_ori + r_grip across the table", "the curation study eq. 8"),
    "rms_jerk": Column("m/s^3", f"RMS third derivative of {EEF_POS}", "the quality-metrics article Jerk metric"),
    "eef_speed_cv": Column("-", "std / mean of end-effector speed", "the quality-metrics article Velocity variance"),
    "joint_speed_frac_max": Column("-", "max |qdot| / the robot's rated joint speed", "the quality-metrics article Joint velocity limits"),
    "nut_x0": Column("m", "object start x, obs['object'][0, object_pos.start]", "the quality-metrics article Object position coverage"),
    "nut_y0": Column("m", "object start y, obs['object'][0, object_pos.start + 1]", "the quality-metrics article Object position coverage"),
    "grasp_step": Column("step", "first grasp contact", "the quality-metrics article Grasp pose diversity"),
    "grasp_qx": Column("-", "end-effector quaternion at grasp (xyzw)", "the quality-metrics article Grasp pose diversity"),
    "grasp_qy": Column("-", "", "the quality-metrics article Grasp pose diversity"),
    "grasp_qz": Column("-", "", "the quality-metrics article Grasp pose diversity"),
    "grasp_qw": Column("-", "", "the quality-metrics article Grasp pose diversity"),
}
_GRASP = ("grasp_step", "grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw")
_PER_EPISODE = [c for c in COLUMNS if c != "smooth_ranked"]


def _grasp(ep: EpisodeRecord) -> tuple[float, ...]:
    step, q = grasp_orientation(ep)
    return (float(step), *map(float, q))


_NO_ROBOT = "the robot is unknown (no robot descriptor), so are its rated joint speeds"


def _nut(ep: EpisodeRecord, pos_index: int | None) -> tuple[float, ...]:
    if pos_index is None:
        raise MetricInputError("obs['object']: the task's object layout is unknown (no task descriptor)")
    if ep.obs is None or "object" not in ep.obs:
        raise MetricInputError("obs['object']: missing")
    return nut_start_xy(ep.obs["object"], pos_index)


def _pos_index(task: TaskDescriptor | None, default: int | None) -> int | None:
    return default if task is None else task.object_slice("object_pos").start


def _joint_speed(joint_vel: Any, robot: RobotDescriptor | None) -> float:
    if robot is None:
        raise MetricInputError(_NO_ROBOT)
    return kin.max_joint_speed_fraction(joint_vel, robot.joint_vel_limits)


def episode_metrics(
    ep: EpisodeRecord,
    control_freq: float | None = None,
    rot_scale: float = 1.0,
    *,
    task: TaskDescriptor | None = None,
    robot: RobotDescriptor | None = None,
    object_pos_index: int | None = None,
) -> tuple[dict[str, float], dict[str, str]]:
    """Every per-episode metric of :data:`COLUMNS` except ``smooth_ranked`` (a cross-episode rank).

    Returns ``(values, reasons)``: ``values[name]`` is a float (NaN where it could not be
    computed) and ``reasons[name]`` says why, only for the NaN ones. ``control_freq`` (Hz) sets
    ``dt`` for duration, jerk and speed (default: ``task``'s, else robosuite's default
    :data:`~dq_datasets.tasks.DEFAULT_CONTROL_FREQ`); ``rot_scale`` goes to
    :func:`~dq_datasets.metrics.smoothness.orientation_smoothness`. ``task`` (the file's
    :class:`~dq_datasets.tasks.TaskDescriptor`) gives the object layout, or ``object_pos_index``
    the first column of the object position in ``obs["object"]``; with neither, ``nut_x0`` /
    ``nut_y0`` are NaN. ``robot`` (a :class:`~dq_datasets.robots.RobotDescriptor`) gives the
    rated joint speeds; without it ``joint_speed_frac_max`` is NaN.

    >>> T = 30; t = np.arange(T) / 20.0
    >>> ep = EpisodeRecord(obs={"robot0_eef_pos": np.column_stack([0.1 * t, 0 * t, 0 * t])},
    ...                    actions=np.zeros((T, 7)), rewards=np.zeros(T), dones=np.zeros(T))
    >>> values, reasons = episode_metrics(ep)
    >>> values["length"], round(values["rms_jerk"], 9), values["smooth_action"]
    (30.0, 0.0, 0.0)
    >>> reasons["joint_speed_frac_max"]
    'the robot is unknown (no robot descriptor), so are its rated joint speeds'
    """
    if control_freq is None:
        control_freq = task.control_freq if task is not None else DEFAULT_CONTROL_FREQ
    pos_index = _pos_index(task, object_pos_index)
    obs = ep.obs if ep.obs is not None else {}
    act = ep.actions
    single: dict[str, Callable[[], float]] = {
        "length": lambda: sm.trajectory_length(act),
        "duration_s": lambda: kin.duration(sm.trajectory_length(act), control_freq),
        "success": lambda: episode_success(ep.successes, ep.metadata),
        "rubric": lambda: rubric_score(ep.task_stages),
        "smooth_action": lambda: sm.action_smoothness(act),
        "smooth_pos": lambda: sm.position_smoothness(act),
        "smooth_ori_rad": lambda: sm.orientation_smoothness(act, rot_scale),
        "gripper_transitions": lambda: sm.gripper_transitions(act),
        "rms_jerk": lambda: kin.rms_jerk(obs.get(EEF_POS), control_freq),
        "eef_speed_cv": lambda: kin.speed_cv(obs.get(EEF_POS), control_freq),
        "joint_speed_frac_max": lambda: _joint_speed(obs.get(JOINT_VEL), robot),
    }
    values: dict[str, float] = {}
    reasons: dict[str, str] = {}
    for name, fn in single.items():
        try:
            values[name] = float(fn())
        except MetricInputError as exc:
            values[name], reasons[name] = float("nan"), str(exc)
    parts: tuple[tuple[tuple[str, ...], Callable[[], tuple[float, ...]]], ...] = (
        (("nut_x0", "nut_y0"), lambda: _nut(ep, pos_index)),
        (_GRASP, lambda: _grasp(ep)),
    )
    for names, fn in parts:
        try:
            values.update(zip(names, fn()))
        except MetricInputError as exc:
            for n in names:
                values[n], reasons[n] = float("nan"), str(exc)
    return {k: values[k] for k in _PER_EPISODE}, reasons


def metrics_table(
    episodes: Iterable[tuple[str, EpisodeRecord]],
    control_freq: float | None = None,
    rot_scale: float = 1.0,
    metadata_keys: Sequence[str] = (),
    *,
    task: TaskDescriptor | None = None,
    robot: RobotDescriptor | None = None,
    object_pos_index: int | None = None,
) -> pd.DataFrame:
    """One row per episode (index ``demo``), one column per :data:`COLUMNS` entry, plus
    ``metadata_keys`` copied from each episode's metadata (e.g. ``("operator", "tier")``) and a
    ``reasons`` column (``"metric: reason; ..."``, empty when all were computed).

    ``smooth_ranked`` (the curation study eq. 8) ranks the episodes of this table against each other
    (:func:`add_smooth_ranked` recomputes it for another set of rows). ``task``, ``robot``,
    ``control_freq`` and ``object_pos_index`` are :func:`episode_metrics`' (with a ``task``, its
    control frequency is used).

    >>> T = 10; eps = []
    >>> for i, g in enumerate(([-1] * T, [-1, 1] * 5, [1] * T)):
    ...     a = np.zeros((T, 7)); a[:, 6] = g; a[:, 0] = np.linspace(0, 0.1 * i, T)
    ...     eps.append((f"demo_{i}", EpisodeRecord(obs={}, actions=a, rewards=np.zeros(T), dones=np.zeros(T))))
    >>> tab = metrics_table(eps)
    >>> tab["gripper_transitions"].tolist(), tab["smooth_ranked"].tolist()
    ([0.0, 9.0, 0.0], [4.5, 7.0, 6.5])
    """
    if task is not None:
        control_freq = task.control_freq
    rows, index, reason_col = [], [], []
    for name, ep in episodes:
        values, reasons = episode_metrics(ep, control_freq, rot_scale, task=task, robot=robot,
                                          object_pos_index=object_pos_index)
        meta = ep.metadata or {}
        for key in metadata_keys:
            values[key] = meta.get(key)  # type: ignore[assignment]
        rows.append(values)
        index.append(str(name))
        reason_col.append(reasons)
    cols = _PER_EPISODE + list(metadata_keys)
    table = pd.DataFrame(rows, index=pd.Index(index, name="demo"), columns=pd.Index(cols))
    if table.empty:
        table = table.astype({c: np.float64 for c in _PER_EPISODE})
    table.insert(list(table.columns).index("gripper_transitions") + 1, "smooth_ranked", np.nan)
    table["reasons"] = ["; ".join(f"{k}: {v}" for k, v in r.items()) for r in reason_col]
    return add_smooth_ranked(table)


_RANK_REASON = "smooth_ranked: a component (smooth_pos, smooth_ori_rad, gripper_transitions) is NaN"


def add_smooth_ranked(table: pd.DataFrame) -> pd.DataFrame:
    """``smooth_ranked`` (the curation study eq. 8) of ``table``'s rows ranked against each other.

    A cross-episode rank is a function of the set it ranks: a view recomputes it over its own
    episodes (so a sub-view ranks within itself). Returns a new table; ``reasons`` is updated.
    """
    out = table.copy()
    ranked = sm.ranked_combination(
        out["smooth_pos"].to_numpy(dtype=float),
        out["smooth_ori_rad"].to_numpy(dtype=float),
        out["gripper_transitions"].to_numpy(dtype=float),
    )
    out["smooth_ranked"] = ranked
    if "reasons" in out.columns:
        cleaned = [
            "; ".join(p for p in str(r).split("; ") if p and not p.startswith("smooth_ranked: "))
            for r in out["reasons"].fillna("")
        ]
        out["reasons"] = [
            "; ".join(filter(None, [c, _RANK_REASON])) if not np.isfinite(v) else c for c, v in zip(cleaned, ranked)
        ]
    return out


def split_reasons(text: str) -> dict[str, str]:
    """The ``reasons`` cell of :func:`metrics_table` back as ``{metric: reason}``.

    >>> split_reasons("rubric: task_stages: missing; success: successes: missing")
    {'rubric': 'task_stages: missing', 'success': 'successes: missing'}
    """
    out = {}
    for part in filter(None, (p.strip() for p in str(text).split("; "))):
        k, _, v = part.partition(": ")
        out[k] = v
    return out


def quality_flags(table: pd.DataFrame) -> pd.DataFrame:
    """The quality-metrics article's marks on a :func:`metrics_table` as nullable booleans (``<NA>`` where the
    metric is NaN): ``jerk_good`` (< 2 m/s^3), ``jerk_review`` (> 5 m/s^3), ``speed_cv_ok``
    (< 0.6), ``joint_speed_reject`` (> 80 % of the rated limit), ``rubric_keep`` (>= 3).
    """
    def flag(col: str, test: Callable[[pd.Series], Any]) -> pd.Series:
        v = pd.Series(table[col])
        return pd.Series(test(v).astype("boolean")).mask(v.isna())

    return pd.DataFrame(
        {
            "jerk_good": flag("rms_jerk", lambda v: v < kin.JERK_GOOD),
            "jerk_review": flag("rms_jerk", lambda v: v > kin.JERK_REVIEW),
            "speed_cv_ok": flag("eef_speed_cv", lambda v: v < kin.SPEED_CV_TARGET),
            "joint_speed_reject": flag("joint_speed_frac_max", lambda v: v > kin.JOINT_SPEED_REJECT),
            "rubric_keep": flag("rubric", lambda v: v >= RUBRIC_KEEP),
        },
        index=table.index,
    )
