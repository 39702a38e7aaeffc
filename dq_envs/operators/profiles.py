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
from typing import Any, Final, Literal, get_args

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
    """Std of translational action noise, as a fraction of the commanded speed (per axis):
    signal-dependent motor noise, so a fast operator's actions change more from step to step."""
    noise_floor: float = 0.0
    """Std of speed-independent tremor on the translational action (per axis)."""
    rot_noise: float = 0.0
    """Std of rotational action noise (per axis), scaled like the translational noise."""
    noise_corr: float = 0.0
    """Step-to-step correlation of the action noise, in [0, 1): a steadier hand (higher value)
    gives the same noise power with smaller action changes."""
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
    tempo_std: float = 0.0
    """Std of the per-episode log speed factor (some attempts are brisker than others)."""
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
    give_up_prob: float = 0.0
    """Chance of abandoning the attempt after each fumble (a grasp that closes on nothing, a nut
    lost on the way, an insertion that will not go); an abandoned attempt ends as a failure, like
    a teleoperator resetting the scene."""
    max_grasps: int = 8
    """Grasp attempts after which the operator abandons the attempt (patience)."""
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
    place_yaw_pref: float | None = None
    """Habitual gripper yaw (world, rad) at the placement: the operator picks the grasp side and
    the nut placement whose final hand orientation is closest to it (None: the shortest turn)."""
    tilt: tuple[float, float] = (0.0, 0.0)
    """Habitual tilt of the hand away from vertical while moving with an empty hand, as a
    (x, y) component of the approach axis in the world frame (about sin of the tilt angle)."""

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
        if not 0.0 <= self.noise_corr < 1.0:
            problems.append(f"noise_corr={self.noise_corr!r} must lie in [0, 1)")
        if self.max_grasps < 1:
            problems.append(f"max_grasps={self.max_grasps!r} must be >= 1")
        if float(np.hypot(*self.tilt)) > 0.25:
            problems.append(f"tilt={self.tilt!r} must have a norm <= 0.25 (about 14 degrees)")
        for field in ("hesitate_prob", "premature_close_prob", "early_lift_prob", "fidget_prob",
                      "random_yaw_prob", "give_up_prob"):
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

# Skill: per-operator ranges that depend on the tier, one row per OperatorProfile field (plus
# helpers): (low, high) for (proficient, better, okay, worse), drawn uniformly per operator;
# integer fields inclusive. The model of human teleoperation behind them (the curation study, table 9
# reading): better operators are fast and decisive (high caps and gains, little smoothing, few
# pauses) and, by the speed-accuracy trade-off, commit to a grasp with a looser tolerance, so
# they now and then regrasp, quickly; okay operators are slower and careful; worse operators are
# slow and cautious (heavy smoothing, long hesitations), fumble the gripper (premature closes,
# nervous close-reopens, nearly always) and give up on an attempt after a fumble more often. Okay
# and worse operators also jiggle the input while unsure (speed-independent ``noise_floor``), a
# steady part of their action changes; a better operator's action changes come from moving fast.
# ``noise_gain`` is practice: it scales the hand's motor-noise habit (``_NOISE_BANDS``), so a worse
# operator's shaky hand is shakier than a better one's at the same speed.
# What each group does to the curation study's filters (benchmarks/bench_realism.py measures it):
# speed caps, gains, hesitations and tempo set the length rows; the hand bands with speed
# and noise_gain set the smoothness rows (steady better and worse hands smoothest, okay jiggle in
# the middle, fast shaky better hands roughest); fidget / premature-close / early-lift set the
# gripper rows; give_up and max_grasps set attempt success (and so the quality-metrics article's agreement check).
# How each model version changed these ranges, and what was measured:
# benchmarks/results/operator_model_history.md.
_P, _B, _O, _W = 0, 1, 2, 3
_RANGES: Final[dict[str, tuple[tuple[float, float], ...]]] = {
    #                        proficient      better          okay            worse
    "pos_gain":             ((1.4, 1.5),     (1.5, 1.8),     (1.0, 1.3),     (0.7, 1.0)),
    "integral":             ((0.15, 0.2),    (0.12, 0.2),    (0.06, 0.12),   (0.03, 0.08)),
    "anticipation":         ((1.4, 1.5),     (1.2, 1.6),     (0.9, 1.3),     (0.5, 0.9)),
    "speed_cap":            ((0.85, 0.9),    (0.9, 1.0),     (0.65, 0.8),    (0.5, 0.6)),
    "fine_speed_cap":       ((0.45, 0.5),    (0.4, 0.55),    (0.32, 0.42),   (0.22, 0.32)),
    "inertia":              ((0.1, 0.15),    (0.0, 0.1),     (0.15, 0.3),    (0.35, 0.55)),
    "lag_steps":            ((0, 1),         (0, 1),         (0, 2),         (1, 2)),
    "noise_floor":          ((0.005, 0.01),  (0.005, 0.015), (0.055, 0.07),  (0.04, 0.055)),
    "drift_std":            ((0.005, 0.01),  (0.005, 0.02),  (0.01, 0.03),   (0.02, 0.04)),
    "hesitate_prob":        ((0.1, 0.15),    (0.05, 0.15),   (0.2, 0.35),    (0.3, 0.55)),
    "hesitate_max":         ((3, 5),         (3, 8),         (5, 12),        (6, 13)),
    "grasp_steps":          ((9, 10),        (7, 9),         (9, 13),        (8, 16)),
    "release_steps":        ((5, 6),         (3, 5),         (5, 9),         (6, 14)),
    "tempo_std":            ((0.02, 0.04),   (0.2, 0.3),     (0.15, 0.3),    (0.15, 0.28)),
    "aim_std":              ((0.001, 0.0015), (0.002, 0.004), (0.0015, 0.003), (0.003, 0.006)),
    "aim_bias":             ((0.0, 0.001),   (0.0, 0.0015),  (0.001, 0.002), (0.002, 0.004)),
    "yaw_std":              ((0.02, 0.03),   (0.03, 0.06),   (0.03, 0.06),   (0.06, 0.12)),
    "place_std":            ((0.001, 0.0015), (0.001, 0.003), (0.002, 0.004), (0.003, 0.006)),
    "correction":           ((0.3, 0.35),    (0.3, 0.4),     (0.2, 0.3),     (0.05, 0.12)),
    "tolerance":            ((0.004, 0.005), (0.006, 0.009), (0.004, 0.006), (0.006, 0.01)),
    "premature_close_prob": ((0.0, 0.0),     (0.0, 0.03),    (0.02, 0.08),   (0.23, 0.29)),
    "early_lift_prob":      ((0.0, 0.0),     (0.18, 0.28),   (0.0, 0.03),    (0.1, 0.2)),
    "fidget_prob":          ((0.0, 0.0),     (0.0, 0.0),     (0.1, 0.22),    (0.92, 0.98)),
    "give_up_prob":         ((0.0, 0.0),     (0.0, 0.05),    (0.15, 0.3),    (0.92, 0.97)),
    "max_grasps":           ((8, 8),         (6, 8),         (4, 6),         (3, 3)),
    "noise_gain":           ((1.0, 1.0),     (0.9, 1.0),     (0.95, 1.05),   (1.35, 1.55)),
}
# Style: persistent habits of one operator that do not depend on skill (drawn from the same ranges
# for better, okay and worse; the proficient PH-like operator keeps the expert's habits): how
# shaky and how steady the hand is, hover and carry heights, path curvature, hand tilt and the
# habitual hand orientation at the placement. They make one operator's demos resemble each other.
_STYLE: Final[dict[str, tuple[float, float]]] = {
    "noise_corr":           (0.0, 0.4),
    "approach_height":      (0.04, 0.13),
    "carry_height":         (1.0, 1.055),
    "curvature":            (0.0, 0.4),
    "tilt":                 (0.04, 0.12),
    "random_yaw_prob":      (0.0, 0.1),
    "height_jitter":        (0.002, 0.008),
}
# The hand's steadiness habit: speed-proportional motor noise (``noise_prop``) comes in two
# bands, a steady hand and a shaky one, whatever the skill; with it, how much an operator's
# actions change from step to step follows speed (a fast shaky hand changes most), so action
# smoothness says little about skill, as on robomimic's MH (the curation study's table 9).
_NOISE_BANDS: Final[tuple[tuple[float, float], tuple[float, float]]] = ((0.05, 0.075), (0.24, 0.28))
_PROFICIENT_STYLE: Final[dict[str, float]] = {
    "noise_prop": 0.06, "noise_corr": 0.0, "approach_height": 0.065, "carry_height": 1.01,
    "curvature": 0.07, "random_yaw_prob": 0.02, "height_jitter": 0.005,
}
_TIER_COLUMN: Final[dict[str, int]] = {"proficient": _P, "better": _B, "okay": _O, "worse": _W}
_TIER_SALT: Final[dict[str, int]] = {"proficient": 11, "better": 23, "okay": 37, "worse": 41}
_INT_FIELDS: Final[frozenset[str]] = frozenset({"lag_steps", "grasp_steps", "release_steps",
                                                "hesitate_max", "max_grasps"})


def sample_operator(tier: Tier, operator_seed: int, index: int | None = None) -> OperatorProfile:
    """Draw the fixed personality of one operator of ``tier``, deterministically from the seed.

    Args:
        tier: ``"better"``, ``"okay"``, ``"worse"`` (robomimic MH-like skill tiers) or
            ``"proficient"`` (PH-like: narrow ranges near the expert; a PH-like set uses one
            proficient operator, e.g. seed 0, for all its demos).
        operator_seed: any non-negative integer; the same (tier, seed) gives the same profile.
        index: the operator's 1-based index within its tier in a recipe, or None. With it, the
            hand's steadiness (``noise_prop``) is stratified: odd indices get a steady hand, even
            ones a shaky hand, so that a tier's operators (two per tier in robomimic's MH) span
            the habit instead of landing in one corner of it; without it, the band is drawn.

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
    values: dict[str, Any] = {}
    column = _TIER_COLUMN[tier]
    for key, row in _RANGES.items():
        lo, hi = row[column]
        if key in _INT_FIELDS:
            values[key] = int(rng.integers(int(lo), int(hi) + 1))
        else:
            values[key] = float(rng.uniform(lo, hi))
    # Style, from its own generator so that skill ranges can change without reshuffling habits.
    srng = np.random.default_rng([int(operator_seed), _TIER_SALT[tier], 1])
    style = {key: float(srng.uniform(lo, hi)) for key, (lo, hi) in _STYLE.items()}
    u = float(srng.uniform())
    if index is not None:
        if int(index) != index or index < 1:
            raise InvalidArgument(f"index must be a positive integer, got {index!r}")
        band = (int(index) - 1) % 2
    else:
        band = int(srng.integers(2))
    lo, hi = _NOISE_BANDS[band]
    # Practice lowers signal-dependent motor noise: the tier scales the habit's level.
    style["noise_prop"] = (lo + (hi - lo) * u) * float(values.pop("noise_gain"))
    tilt_dir = float(srng.uniform(0.0, 2.0 * np.pi))
    curv_sign = float(srng.choice([-1.0, 1.0]))
    yaw_pref = float(srng.uniform(-np.pi, np.pi))
    if tier == "proficient":
        values.update(_PROFICIENT_STYLE)
    else:
        tilt = style.pop("tilt")
        values.update(style)
        values["curvature"] = float(values["curvature"]) * curv_sign
        values["tilt"] = (tilt * float(np.cos(tilt_dir)), tilt * float(np.sin(tilt_dir)))
        values["place_yaw_pref"] = yaw_pref
    # Signed / structured fields.
    bias = float(values.pop("aim_bias"))
    angle = rng.uniform(0.0, 2.0 * np.pi)
    values["aim_bias"] = (bias * float(np.cos(angle)), bias * float(np.sin(angle)))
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
