"""Per-episode metrics read through an :class:`~dq_embodiment.schema.Embodiment`: which columns are
joints, grippers and end effectors, in which units, comes from the schema, never from a literal.

:func:`embodied_metrics` returns the joint-space columns (:data:`JOINT_COLUMNS`) for every arm
(the table holds the worst arm: the largest jerk, speed variation, frozen and idle fractions,
the smallest limit margin) and the end-effector ones where the embodiment has an end-effector
observation or a kinematic chain with joint angles in radians. Joint values are converted to
radians where that is a fact (degrees; LeRobot's normalised units with a calibration file);
otherwise the joint metrics are in the data's own unit, and every metric that needs radians or
metres is NaN with the reason.

>>> from dq_embodiment.lerobot import embodiment_from_info
>>> from dq_datasets.schema import EpisodeRecord
>>> emb = embodiment_from_info({"robot_type": "so101_follower", "fps": 30,
...     "features": {"action": {"shape": [6], "names": None}, "observation.state": {"shape": [6], "names": None}}})
>>> q = np.zeros((40, 6)); q[:, 0] = np.linspace(-50, 50, 40)
>>> values, reasons = embodied_metrics(EpisodeRecord(obs={"state": q}, actions=q, rewards=np.zeros(40),
...     dones=np.zeros(40)), emb, obs_key=lambda k: "state")
>>> round(values["joint_rms_jerk"], 6), values["joint_limit_margin"]
(0.0, 0.25)
>>> reasons["joint_speed_frac_max"].startswith("joint values are in LeRobot's RANGE_M100_100 units")
True
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from dq_datasets.metrics import joints as jm
from dq_datasets.metrics._checks import MetricInputError
from dq_datasets.schema import EpisodeRecord
from dq_embodiment.schema import ActionKind, Arm, Embodiment, Field, Role
from dq_embodiment.units import Calibration, UnitsUnknown, to_radians

__all__ = ["JOINT_COLUMNS", "embodied_metrics", "TIMESTAMP_KEY"]

TIMESTAMP_KEY = "timestamp"  # per-step times (s) where the source records them (LeRobot's timestamp column)

#: name -> (unit, meaning). Joint units are radians where the data's unit converts, else the data's own.
JOINT_COLUMNS: dict[str, tuple[str, str]] = {
    "joint_smooth": ("joint unit", "mean ||q_{t+1} - q_t|| over an arm's joints (the curation study eq. 4 on joints)"),
    "joint_rms_jerk": ("joint unit/s^3", "RMS third derivative of an arm's joint positions"),
    "joint_speed_cv": ("-", "std / mean of an arm's joint-space speed"),
    "frozen_frac": ("-", f"steps in runs of >= {jm.FROZEN_MIN_RUN} identical actions of an arm"),
    "idle_frac": ("-", f"steps slower than {jm.IDLE_FRACTION:g} of the episode's 95th-percentile joint speed"),
    "joint_limit_margin": ("-", "closest approach to a joint limit, fraction of the joint's range"),
    "eef_path_m": ("m", "end-effector path length"),
}


def _columns(x: Any, cols: slice | np.ndarray) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2:
        raise MetricInputError(f"expected a (T, D) array, got shape {a.shape}")
    return a[:, cols]


def _joint_source(emb: Embodiment, arm: Arm, ep: EpisodeRecord, obs_key: Callable[[str], str]) -> tuple[np.ndarray, Field]:
    """An arm's joint positions: the observed ones, else the commanded absolute targets."""
    obs = ep.obs or {}
    for f in emb.obs_fields(Role.JOINT_POS, arm=arm.name or None):
        key = obs_key(f.key)
        if key in obs:
            return _columns(obs[key], f.cols), f
    for f in emb.action_fields(ActionKind.ABS_JOINT_POS, arm=arm.name or None):
        return _columns(ep.actions, f.cols), f
    raise MetricInputError(f"arm {arm.name or emb.name!r}: no joint positions (observed or commanded)")


def _radians(values: np.ndarray, f: Field, calibration: Calibration | None) -> np.ndarray:
    return to_radians(values, f.unit, calibration, list(f.names) if f.names else None)


def _arm_values(emb: Embodiment, arm: Arm, ep: EpisodeRecord, t: np.ndarray, obs_key: Callable[[str], str],
                calibration: Calibration | None) -> dict[str, Callable[[], float]]:
    @functools.cache
    def source() -> tuple[np.ndarray, Field]:  # read once per arm and episode, shared by every metric
        return _joint_source(emb, arm, ep, obs_key)

    @functools.cache
    def radians() -> np.ndarray | str:  # the joint angles in rad, or why they cannot be
        values, f = source()
        try:
            return _radians(values, f, calibration)
        except UnitsUnknown as exc:
            return str(exc)

    def q() -> np.ndarray:
        return source()[0]

    def q_rad() -> np.ndarray:
        rad = radians()
        if isinstance(rad, str):
            raise MetricInputError(rad)
        return rad

    def q_best() -> np.ndarray:  # radians where they are a fact, else the data's unit
        rad = radians()
        return q() if isinstance(rad, str) else rad

    def margin() -> float:
        values, f = source()
        if f.low:
            return jm.limit_margin(values, np.array(f.low), np.array(f.high))
        if not emb.known:
            raise MetricInputError("robot unknown: no joint limits")
        rad = q_rad()
        return jm.limit_margin(rad, arm.limits[:, 0], arm.limits[:, 1])

    def frozen() -> float:
        fields = emb.action_fields(arm=arm.name or None) or emb.action
        cols = np.concatenate([np.arange(f.start, f.stop) for f in fields])
        return jm.frozen_fraction(_columns(ep.actions, cols))

    def speed_frac() -> float:
        if not emb.known:
            raise MetricInputError("robot unknown: no rated joint speeds")
        return jm.speed_fraction(q_rad(), t, arm.rated_speeds)

    return {
        "joint_smooth": lambda: jm.step_smoothness(q_best()),
        "joint_rms_jerk": lambda: jm.rms_jerk(q_best(), t),
        "joint_speed_cv": lambda: jm.speed_cv(q(), t),
        "frozen_frac": frozen,
        "idle_frac": lambda: jm.idle_fraction(q(), t),
        "joint_limit_margin": margin,
        "joint_speed_frac_max": speed_frac,
        "eef_path_m": lambda: _eef_path(emb, arm, ep, obs_key, q_rad),
    }


def _eef_positions(emb: Embodiment, arm: Arm, ep: EpisodeRecord, obs_key: Callable[[str], str],
                   q_rad: Callable[[], np.ndarray]) -> np.ndarray:
    obs = ep.obs or {}
    for f in emb.obs_fields(Role.EEF_POS, arm=arm.name or None):
        key = obs_key(f.key)
        if key in obs:
            return _columns(obs[key], f.cols)
    if arm.chain is None:
        raise MetricInputError(f"arm {arm.name or emb.name!r}: no end-effector observation and no kinematic chain")
    return arm.chain.positions(q_rad())


def _eef_path(emb: Embodiment, arm: Arm, ep: EpisodeRecord, obs_key: Callable[[str], str],
              q_rad: Callable[[], np.ndarray]) -> float:
    return jm.path_length(_eef_positions(emb, arm, ep, obs_key, q_rad))


# Aggregation over arms: the worst arm.
_WORST: dict[str, Callable[[list[float]], float]] = {"joint_limit_margin": min, "eef_path_m": sum}


def embodied_metrics(ep: EpisodeRecord, emb: Embodiment, *, calibration: Calibration | None = None,
                     obs_key: Callable[[str], str] = lambda k: k, rate_hz: float | None = None) -> tuple[dict[str, float], dict[str, str]]:
    """:data:`JOINT_COLUMNS` and ``joint_speed_frac_max`` of one episode, worst arm first.

    ``obs_key`` maps an embodiment field's key to the episode's obs key (a LeRobot feature
    ``observation.state`` is stored as ``state``); ``rate_hz`` overrides the embodiment's rate.
    Returns ``(values, reasons)`` like :func:`~dq_datasets.metrics.table.episode_metrics`.
    """
    names = [*JOINT_COLUMNS, "joint_speed_frac_max"]
    values: dict[str, float] = {}
    reasons: dict[str, str] = {}
    try:
        ts = (ep.obs or {}).get(TIMESTAMP_KEY)
        t = jm.step_times(len(ep.actions), rate_hz if rate_hz is not None else emb.rate_hz, ts)
    except MetricInputError as exc:
        t, why = None, str(exc)
    if not emb.arms:
        why = f"{emb.name}: no arm with joints in the embodiment"
        t = None
    per: dict[str, list[float]] = {n: [] for n in names}
    if t is not None:
        for arm in emb.arms:
            for name, fn in _arm_values(emb, arm, ep, t, obs_key, calibration).items():
                try:
                    per[name].append(float(fn()))
                except MetricInputError as exc:
                    reasons.setdefault(name, f"{arm.name + ': ' if len(emb.arms) > 1 else ''}{exc}")
    for name in names:
        got: list[Any] = per[name]
        if t is None:
            values[name], reasons[name] = float("nan"), why
        elif name in reasons or not got:
            values[name] = float("nan")
            reasons.setdefault(name, "no arm gave a value")
        else:
            values[name] = float(_WORST.get(name, max)(got))
    return values, reasons
