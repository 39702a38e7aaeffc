"""Operator personalities for the scripted Square demonstrator.

An :class:`OperatorProfile` is a fixed personality: how fast, smooth, precise and patient one
(simulated) human teleoperator is. :func:`sample_operator` draws a personality from ranges that
depend on a skill tier, deterministically from an operator seed, so that all demos of one operator
share their gains, caps, lag, habits and biases, while different operators of a tier differ.
Per-episode variation (aim errors, pauses, noise) is drawn by the expert from its own generator.

>>> a = sample_operator("worse", 3)
>>> a == sample_operator("worse", 3), a.tier
(True, 'worse')
>>> sample_operator("better", 3).speed_cap > sample_operator("worse", 3).speed_cap
True
>>> EXPERT.noise_prop
0.0
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Final, Literal, get_args

import numpy as np
from dq_errors import InvalidArgument

Tier = Literal["better", "okay", "worse", "proficient"]
TIERS: Final[tuple[str, ...]] = get_args(Tier)


@dataclass(frozen=True)
class OperatorProfile:
    """One operator's fixed personality; the defaults are the noise-free scripted expert.

    Units: actions are in the controller's normalised units (1.0 is a 5 cm / 0.5 rad goal offset
    per step), distances in metres, angles in radians, durations in env steps.
    """

    name: str = "expert"
    tier: str = "expert"
    # --- gains, caps and dynamics -------------------------------------------------------------
    pos_gain: float = 1.6
    """Proportional gain: action per (5 cm of) position error."""
    rot_gain: float = 1.4
    """Proportional gain: rotation action per (0.5 rad of) orientation error."""
    speed_cap: float = 1.0
    """Largest norm of the translational action."""
    rot_cap: float = 0.6
    """Largest magnitude of each rotational action component."""
    fine_speed_cap: float = 0.5
    """Largest translational action norm while descending onto the handle or the peg."""
    anticipation: float = 1.5
    """Steps of current velocity the operator looks ahead (braking early); low values overshoot."""
    integral: float = 0.2
    """Integral gain: how much the operator keeps pushing while a small error persists."""
    inertia: float = 0.0
    """First-order smoothing of commands, in [0, 1); with lag it gives overshoot and corrections."""
    lag_steps: int = 0
    """Observation / reaction delay: the operator acts on the state this many steps old."""
    # --- noise ---------------------------------------------------------------------------------
    noise_prop: float = 0.0
    """Std of translational action noise, as a fraction of the commanded speed (per axis)."""
    noise_floor: float = 0.0
    """Std of speed-independent tremor on the translational action (per axis)."""
    rot_noise: float = 0.0
    """Std of rotational action noise (per axis), scaled like the translational noise."""
    drift_std: float = 0.0
    """Std of a slow (Ornstein-Uhlenbeck) drift added to the translational command."""
    # --- timing -------------------------------------------------------------------------------
    hesitate_prob: float = 0.0
    """Chance of a pause when a phase changes."""
    hesitate_steps: tuple[int, int] = (0, 0)
    """Inclusive range of a pause's length."""
    grasp_steps: int = 9
    """Steps the gripper is held closed before lifting."""
    release_steps: int = 5
    """Steps the gripper is held open before retreating."""
    # --- aim ----------------------------------------------------------------------------------
    aim_std: float = 0.0
    """Std of the per-attempt grasp aim error in the horizontal plane (m)."""
    aim_bias: tuple[float, float] = (0.0, 0.0)
    """Systematic grasp aim offset (along the handle, across the handle), m."""
    aim_z_std: float = 0.0
    """Std of the per-attempt grasp height error (m)."""
    yaw_std: float = 0.0
    """Std of the per-attempt gripper yaw error at the grasp (rad)."""
    place_std: float = 0.0
    """Std of the per-attempt placement aim error (m)."""
    correction: float = 1.0
    """Fraction of the aim error corrected per step once close (visual correction), in (0, 1]."""
    tolerance: float = 0.004
    """Horizontal error accepted before committing to a grasp or to lowering the nut (m)."""
    # --- failures -----------------------------------------------------------------------------
    premature_close_prob: float = 0.0
    """Chance per grasp attempt of closing the gripper too high, before reaching the handle."""
    early_lift_prob: float = 0.0
    """Chance per grasp attempt of lifting before the fingers have closed."""
    fidget_prob: float = 0.0
    """Chance per grasp attempt of a nervous close-reopen of the gripper on the way down."""
    # --- approach style ------------------------------------------------------------------------
    approach_height: float = 0.06
    """Hover height above the grasp point before descending (m)."""
    carry_height: float = 1.0
    """Height of the grip site while carrying the nut (m); the peg top is at 0.95, and above about
    1.08 the arm is nearly stretched out over the peg, where the OSC barely moves it."""
    curvature: float = 0.0
    """Sideways bulge of transit moves, as a fraction of the remaining distance (signed)."""
    random_yaw_prob: float = 0.0
    """Chance of choosing a random feasible grasp / placement instead of the shortest turn."""
    height_jitter: float = 0.0
    """Std of the per-episode jitter of the approach and carry heights (m)."""

    def __post_init__(self) -> None:
        problems = []
        if not 0.0 <= self.inertia < 1.0:
            problems.append(f"inertia={self.inertia!r} must lie in [0, 1)")
        if not 0.0 < self.correction <= 1.0:
            problems.append(f"correction={self.correction!r} must lie in (0, 1]")
        if self.lag_steps < 0 or self.lag_steps > 20:
            problems.append(f"lag_steps={self.lag_steps!r} must lie in [0, 20]")
        if self.speed_cap <= 0 or self.fine_speed_cap <= 0 or self.rot_cap <= 0:
            problems.append("speed_cap, fine_speed_cap and rot_cap must be positive")
        if self.pos_gain <= 0 or self.rot_gain <= 0:
            problems.append("pos_gain and rot_gain must be positive")
        lo, hi = self.hesitate_steps
        if lo < 0 or hi < lo:
            problems.append(f"hesitate_steps={self.hesitate_steps!r} must be (lo, hi) with "
                            "0 <= lo <= hi")
        for field in ("hesitate_prob", "premature_close_prob", "early_lift_prob", "fidget_prob",
                      "random_yaw_prob"):
            value = getattr(self, field)
            if not 0.0 <= value <= 1.0:
                problems.append(f"{field}={value!r} must be a probability in [0, 1]")
        if not 0.98 <= self.carry_height <= 1.08:
            problems.append(f"carry_height={self.carry_height!r} must lie in [0.98, 1.08]: lower "
                            "hits the peg, higher leaves the arm little reach over the peg")
        if problems:
            raise InvalidArgument("invalid OperatorProfile: " + "; ".join(problems))

    def to_dict(self) -> dict[str, object]:
        """The profile as a plain dict (for file headers / episode metadata)."""
        return dataclasses.asdict(self)


EXPERT: Final[OperatorProfile] = OperatorProfile()
"""The noise-free scripted expert."""

# Per-operator ranges, one row per OperatorProfile field (plus two helpers): (low, high) for the
# tiers (proficient, better, okay, worse), drawn uniformly per operator. Reading across a row shows
# how skill degrades; integer fields are drawn inclusive.
_P, _B, _O, _W = 0, 1, 2, 3
_RANGES: Final[dict[str, tuple[tuple[float, float], ...]]] = {
    #                        proficient      better          okay            worse
    "pos_gain":             ((1.4, 1.5),     (1.3, 1.6),     (0.9, 1.3),     (0.7, 1.0)),
    "integral":             ((0.15, 0.2),    (0.12, 0.2),    (0.06, 0.12),   (0.03, 0.08)),
    "anticipation":         ((1.4, 1.5),     (1.2, 1.6),     (0.8, 1.3),     (0.4, 0.9)),
    "speed_cap":            ((0.85, 0.9),    (0.7, 0.85),    (0.5, 0.7),     (0.35, 0.5)),
    "fine_speed_cap":       ((0.45, 0.5),    (0.35, 0.45),   (0.25, 0.35),   (0.18, 0.28)),
    "inertia":              ((0.1, 0.15),    (0.05, 0.2),    (0.2, 0.35),    (0.3, 0.5)),
    "lag_steps":            ((0, 1),         (0, 1),         (1, 2),         (1, 3)),
    "noise_prop":           ((0.05, 0.07),    (0.05, 0.12),   (0.15, 0.3),    (0.3, 0.5)),
    "noise_floor":          ((0.005, 0.01),  (0.005, 0.02),  (0.01, 0.025),  (0.02, 0.04)),
    "drift_std":            ((0.005, 0.01),  (0.005, 0.02),  (0.01, 0.03),   (0.02, 0.04)),
    "hesitate_prob":        ((0.1, 0.15),    (0.1, 0.25),    (0.25, 0.45),   (0.4, 0.7)),
    "hesitate_max":         ((3, 5),         (3, 8),         (5, 12),        (8, 20)),
    "grasp_steps":          ((9, 10),        (8, 11),        (8, 14),        (7, 16)),
    "release_steps":        ((5, 6),         (4, 7),         (5, 10),        (6, 14)),
    "aim_std":              ((0.001, 0.0015), (0.0005, 0.002), (0.002, 0.004), (0.004, 0.007)),
    "aim_bias":             ((0.0, 0.001),   (0.0, 0.0015),  (0.001, 0.003), (0.002, 0.005)),
    "yaw_std":              ((0.02, 0.03),   (0.01, 0.04),   (0.04, 0.08),   (0.08, 0.15)),
    "place_std":            ((0.001, 0.0015), (0.0005, 0.002), (0.002, 0.004), (0.004, 0.007)),
    "correction":           ((0.3, 0.35),    (0.25, 0.4),    (0.1, 0.2),     (0.05, 0.12)),
    "tolerance":            ((0.004, 0.005), (0.004, 0.006), (0.005, 0.008), (0.007, 0.011)),
    "premature_close_prob": ((0.0, 0.0),     (0.0, 0.02),    (0.05, 0.15),   (0.12, 0.25)),
    "early_lift_prob":      ((0.0, 0.0),     (0.0, 0.02),    (0.02, 0.06),   (0.05, 0.12)),
    "fidget_prob":          ((0.0, 0.0),     (0.0, 0.05),    (0.1, 0.25),    (0.2, 0.4)),
    "approach_height":      ((0.06, 0.07),   (0.05, 0.08),   (0.05, 0.12),   (0.04, 0.15)),
    "carry_height":         ((1.0, 1.02),    (1.0, 1.03),    (1.0, 1.045),   (1.0, 1.06)),
    "curvature":            ((0.05, 0.1),    (0.0, 0.15),    (0.1, 0.3),     (0.2, 0.45)),
    "random_yaw_prob":      ((0.0, 0.05),    (0.0, 0.15),    (0.1, 0.35),    (0.3, 0.6)),
    "height_jitter":        ((0.004, 0.006), (0.002, 0.008), (0.004, 0.01),  (0.005, 0.012)),
}
_TIER_COLUMN: Final[dict[str, int]] = {"proficient": _P, "better": _B, "okay": _O, "worse": _W}
_TIER_SALT: Final[dict[str, int]] = {"proficient": 11, "better": 23, "okay": 37, "worse": 41}
_INT_FIELDS: Final[frozenset[str]] = frozenset({"lag_steps", "grasp_steps", "release_steps",
                                                "hesitate_max"})


def sample_operator(tier: Tier, operator_seed: int) -> OperatorProfile:
    """Draw the fixed personality of one operator of ``tier``, deterministically from the seed.

    Args:
        tier: ``"better"``, ``"okay"``, ``"worse"`` (robomimic MH-like skill tiers) or
            ``"proficient"`` (PH-like: narrow ranges near the expert; a PH-like set uses one
            proficient operator, e.g. seed 0, for all its demos).
        operator_seed: any non-negative integer; the same (tier, seed) gives the same profile.

    Raises:
        ValueError: for an unknown tier or a negative seed.

    >>> sample_operator("okay", 0).name
    'okay-0'
    """
    if tier not in _TIER_COLUMN:
        raise InvalidArgument(f"unknown operator tier {tier!r}; use one of {list(_TIER_COLUMN)}")
    if int(operator_seed) != operator_seed or operator_seed < 0:
        raise InvalidArgument(f"operator_seed must be a non-negative integer, got {operator_seed!r}")
    rng = np.random.default_rng([int(operator_seed), _TIER_SALT[tier]])
    values: dict[str, object] = {}
    column = _TIER_COLUMN[tier]
    for key, row in _RANGES.items():
        lo, hi = row[column]
        if key in _INT_FIELDS:
            values[key] = int(rng.integers(int(lo), int(hi) + 1))
        else:
            values[key] = float(rng.uniform(lo, hi))
    # Signed / structured fields.
    bias = float(values.pop("aim_bias"))
    angle = rng.uniform(0.0, 2.0 * np.pi)
    values["aim_bias"] = (bias * float(np.cos(angle)), bias * float(np.sin(angle)))
    values["curvature"] = float(values["curvature"]) * float(rng.choice([-1.0, 1.0]))
    hmax = int(values.pop("hesitate_max"))
    values["hesitate_steps"] = (max(1, hmax // 3), hmax)
    # A human with a long reaction delay moves more gently: cap the gain so that the delayed loop
    # still converges (with some overshoot) instead of oscillating around the target.
    delay = int(values["lag_steps"]) + float(values["inertia"]) / (1.0 - float(values["inertia"]))
    values["pos_gain"] = min(float(values["pos_gain"]), 4.2 / (3.0 + delay))
    values["rot_gain"] = float(values["pos_gain"]) * 0.9
    values["rot_cap"] = 0.6 * float(values["speed_cap"])
    values["rot_noise"] = 0.5 * float(values["noise_prop"])
    values["aim_z_std"] = 0.5 * float(values["aim_std"])
    name = f"{tier}-{int(operator_seed)}"
    return OperatorProfile(name=name, tier=tier, **values)  # type: ignore[arg-type]
