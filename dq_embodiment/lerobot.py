"""The embodiment of a LeRobot dataset, from its ``meta/info.json`` (``robot_type``, the features'
``names`` and shapes, ``fps``) and, where given, its per-feature ``min``/``max`` statistics.

* Keys: LeRobot's ``action`` / ``observation.state`` and openpi's ``actions`` / ``state``
  (:data:`ACTION_KEYS`, :data:`STATE_KEYS`).
* ``names`` in every shape datasets carry them (:func:`feature_names`): a flat list, a nested
  ``[[...]]``, ``{"motors": [...]}`` (or another one-list object), or a placeholder such as
  ``["actions"]`` (fewer names than columns: no names).
* LeRobot's arms (SO-100/101, Koch, their bimanual ``left_``/``right_`` forms) store absolute joint
  targets named ``<joint>.pos``; the body joints are in ``RANGE_M100_100`` or, with
  ``use_degrees``, degrees, and ``info.json`` does not say which. :func:`detect_joint_unit` reads it
  from the statistics (a value beyond +-100 cannot be ``RANGE_M100_100``) and the embodiment's
  ``notes`` state what was assumed. Grippers are ``RANGE_0_100``.
* ALOHA (``robot_type`` ``aloha``): 14 columns, two ViperX arms of 6 joints (rad) and a gripper
  (0-1), left first. Franka via openpi: LIBERO (``panda``, 7 delta end-effector + gripper) and
  DROID (8: joint velocities + absolute gripper), told apart by the action width.
* Any other robot: ``known=False``; columns named ``*.pos`` are joint positions in unknown units,
  a column whose name holds ``gripper`` a gripper; the rest of the action one ``OTHER`` field.

>>> info = {"robot_type": "so101_follower", "fps": 30, "features": {
...     "action": {"dtype": "float32", "shape": [6], "names": [f"{j}.pos" for j in SO101.joint_names + ("gripper",)]},
...     "observation.state": {"dtype": "float32", "shape": [6], "names": None}}}
>>> e = embodiment_from_info(info)
>>> e.name, e.rate_hz, [(f.name, f.unit.value) for f in e.action]
('so101', 30.0, [('joints', 'range_m100_100'), ('gripper', 'range_0_100')])
>>> e.notes[0]
'joint units: RANGE_M100_100 assumed (info.json does not record the mode; no statistics to tell)'
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from dq_embodiment.robots import KOCH, PANDA, ROBOSUITE_PANDA, SO100, SO101, VIPERX, ArmModel
from dq_embodiment.schema import ActionKind, Arm, Embodiment, Field, Gripper, Joint, Role
from dq_embodiment.units import Unit

__all__ = ["ACTION_KEYS", "STATE_KEYS", "ROBOT_TYPES", "feature_names", "detect_joint_unit", "embodiment_from_info",
           "action_key", "state_key"]

ACTION_KEYS = ("action", "actions")
STATE_KEYS = ("observation.state", "state")

# robot_type -> (arm model, arm prefixes). LeRobot 0.4.x names (huggingface/lerobot src/lerobot/robots/);
# so_follower / bi_so_follower are the merged names from 0.4.3.
ROBOT_TYPES: dict[str, tuple[ArmModel, tuple[str, ...]]] = {
    **{t: (SO101, ("",)) for t in ("so101", "so101_follower", "so_follower")},
    **{t: (SO100, ("",)) for t in ("so100", "so100_follower")},
    **{t: (SO101, ("left_", "right_")) for t in ("bi_so101_follower", "bi_so_follower")},
    **{t: (SO100, ("left_", "right_")) for t in ("bi_so100_follower",)},
    **{t: (KOCH, ("",)) for t in ("koch", "koch_follower")},
    **{t: (KOCH, ("left_", "right_")) for t in ("koch_bimanual", "bi_koch_follower")},
    "aloha": (VIPERX, ("left_", "right_")),
}
# Tolerance on |value| <= 100 for RANGE_M100_100 (float32 statistics, rounding of the normalisation).
_RANGE_SLACK = 1e-3


def feature_names(spec: Mapping[str, Any]) -> list[str] | None:
    """One name per column of a vector feature, or ``None`` where the feature does not give them."""
    names, shape = spec.get("names"), spec.get("shape")
    width = shape[0] if isinstance(shape, (list, tuple)) and len(shape) == 1 and isinstance(shape[0], int) else None
    if isinstance(names, Mapping):
        lists = [v for v in names.values() if isinstance(v, list)]
        names = lists[0] if len(lists) == 1 else None
    if isinstance(names, list) and len(names) == 1 and isinstance(names[0], list):
        names = names[0]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names) or width is None or len(names) != width:
        return None
    return list(names)


def _width(spec: Any) -> int | None:
    """The width of a vector feature's ``shape`` ``[n]`` (a positive int), else ``None``."""
    shape = spec.get("shape") if isinstance(spec, Mapping) else None
    if isinstance(shape, (list, tuple)) and len(shape) == 1 and isinstance(shape[0], int) and not isinstance(shape[0], bool) \
            and shape[0] > 0:
        return shape[0]
    return None


def action_key(features: Mapping[str, Any]) -> str | None:
    return next((k for k in ACTION_KEYS if k in features), None)


def state_key(features: Mapping[str, Any]) -> str | None:
    return next((k for k in STATE_KEYS if k in features), None)


def detect_joint_unit(stats: Mapping[str, Any] | None, keys: Sequence[str], cols: Sequence[int]) -> tuple[Unit, str]:
    """The unit of LeRobot arm joint columns ``cols`` of features ``keys``, and the sentence saying why.

    Degrees where the statistics show a value beyond +-100 (``RANGE_M100_100`` cannot hold it),
    else ``RANGE_M100_100`` (the default of LeRobot up to 0.4.3), said to be an assumption.
    """
    seen = False
    for key in keys:
        s = stats.get(key) if stats else None
        if not isinstance(s, Mapping):
            continue
        for stat in ("min", "max"):
            try:
                v = np.asarray(s.get(stat, []), dtype=np.float64).ravel()
            except (TypeError, ValueError):  # statistics that are not numbers say nothing about the unit
                continue
            if cols and v.size > max(cols):
                seen = True
                if np.nanmax(np.abs(v[list(cols)])) > 100 + _RANGE_SLACK:
                    return Unit.DEG, f"joint units: degrees (a {key} {stat} beyond +-100 rules out RANGE_M100_100)"
    why = "no statistics beyond +-100" if seen else "no statistics to tell"
    return Unit.RANGE_M100_100, f"joint units: RANGE_M100_100 assumed (info.json does not record the mode; {why})"


def _lerobot_arms(model: ArmModel, prefixes: tuple[str, ...], names: list[str] | None, width: int,
                  unit: Unit, grip_unit: Unit, key: str, kind: Mapping[str, dict[str, Any]]) -> tuple[list[Field], list[str]] | None:
    """Fields of ``key`` for arms laid out as ``<prefix><joint>[.pos]`` columns; ``None`` if the names do not match."""
    per_arm = [*model.joint_names, *([model.gripper] if model.gripper else [])]
    expected = [f"{p}{n}" for p in prefixes for n in per_arm]
    notes: list[str] = []
    if names is None:
        if width != len(expected):
            return None
        notes.append(f"{key}: no column names; LeRobot's order {expected} assumed")
        index = {n: i for i, n in enumerate(expected)}
    else:
        index = {n.removesuffix(".pos"): i for i, n in enumerate(names)}
        if not set(expected) <= set(index):
            return None
    fields: list[Field] = []
    for p in prefixes:
        arm = p.rstrip("_")
        cols = [index[f"{p}{n}"] for n in model.joint_names]
        if cols != list(range(cols[0], cols[0] + len(cols))):
            return None  # joints not contiguous: the schema's fields are column runs
        low, high = ((-100.0,) * len(cols), (100.0,) * len(cols)) if unit is Unit.RANGE_M100_100 else ((), ())
        fields.append(Field(key, f"{p}joints", cols[0], cols[-1] + 1, unit, arm=arm or None,
                            names=tuple(f"{p}{n}" for n in model.joint_names), low=low, high=high, **kind["joints"]))
        if model.gripper:
            g = index[f"{p}{model.gripper}"]
            glo, ghi = (0.0, 100.0) if grip_unit is Unit.RANGE_0_100 else (0.0, 1.0)
            fields.append(Field(key, f"{p}gripper", g, g + 1, grip_unit, arm=arm or None, names=(f"{p}{model.gripper}",),
                                low=(glo,), high=(ghi,), **kind["gripper"]))
    return fields, notes


_ACTION_KIND: dict[str, dict[str, Any]] = {"joints": {"kind": ActionKind.ABS_JOINT_POS}, "gripper": {"kind": ActionKind.GRIPPER_CONTINUOUS}}
_STATE_ROLE: dict[str, dict[str, Any]] = {"joints": {"role": Role.JOINT_POS}, "gripper": {"role": Role.GRIPPER}}


def _arms(model: ArmModel, prefixes: tuple[str, ...], grip_unit: Unit) -> tuple[tuple[Arm, ...], str]:
    """The arms, each with the model's chain only where its joint zero is the data's, and the note saying which."""
    out = []
    for p in prefixes:
        g = Gripper(f"{p}{model.gripper}", *((0.0, 100.0) if grip_unit is Unit.RANGE_0_100 else (0.0, 1.0)),
                    closed="low", unit=grip_unit) if model.gripper else None
        arm = model.arm(p, g)
        out.append(arm if model.zero_note else replace(arm, chain=None))
    note = model.zero_note or (f"no end-effector metrics: the {model.name} kinematic model's joint zero is not "
                               "LeRobot's calibrated middle")
    return tuple(out), note


def _side(name: str) -> str | None:
    """``left`` / ``right`` for a column named ``left_...`` / ``left....`` (a bimanual set's arm), else ``None``."""
    for side in ("left", "right"):
        if name.startswith((f"{side}_", f"{side}.")):
            return side
    return None


def _generic(name: str, features: Mapping[str, Any], akey: str, skey: str | None, known_note: str) -> Embodiment:
    """Columns from names alone: ``*.pos`` runs as joint positions, ``*gripper*`` as a gripper, a
    ``left``/``right`` prefix as the arm they belong to."""
    def fields(key: str, action: bool) -> list[Field]:
        spec = features[key]
        width = int(spec["shape"][0])
        names = feature_names(spec)
        if names is None:
            return [Field(key, key, 0, width, kind=ActionKind.OTHER) if action else Field(key, key, 0, width, role=Role.OTHER)]

        def kind_of(n: str) -> str:
            return "gripper" if "gripper" in n.lower() else "joint" if n.endswith(".pos") else "other"

        out: list[Field] = []
        i = 0
        while i < width:
            what, side = kind_of(names[i]), _side(names[i])
            j = i + 1
            while j < width and what != "gripper" and kind_of(names[j]) == what and _side(names[j]) == side:
                j += 1
            label = names[i] if j == i + 1 else f"{side + '_' if side else ''}{'joints' if what == 'joint' else 'other'}"
            if action:
                kind = {"gripper": ActionKind.GRIPPER_CONTINUOUS, "joint": ActionKind.ABS_JOINT_POS}.get(what, ActionKind.OTHER)
                out.append(Field(key, label, i, j, names=tuple(names[i:j]), kind=kind, arm=side))
            else:
                role = {"gripper": Role.GRIPPER, "joint": Role.JOINT_POS}.get(what, Role.OTHER)
                out.append(Field(key, label, i, j, names=tuple(names[i:j]), role=role, arm=side))
            i = j
        return out
    action = fields(akey, True)
    obs = fields(skey, False) if skey else []
    per_arm: dict[str | None, list[Joint]] = {}
    for f in action:
        if f.kind is ActionKind.ABS_JOINT_POS:
            per_arm.setdefault(f.arm, []).extend(Joint(n) for n in f.names)
    arms = tuple(Arm(side or "", tuple(js)) for side, js in per_arm.items())
    return Embodiment(name, arms, tuple(action), int(features[akey]["shape"][0]), tuple(obs), known=False,
                      source="the dataset's feature names", notes=(known_note,))


def _robosuite_named(features: Mapping[str, Any], akey: str, skey: str | None, why: str) -> Embodiment | None:
    """A folder without a robot that names its columns as robosuite's Panda descriptor does (DQ's
    export of a robomimic file): the action fields and the ``<obs key>.<element>`` runs of the state,
    each read under its obs key; no arm (the robot is not named, so neither are its joints)."""
    names = feature_names(features[akey])
    if names is None or tuple(names) != ROBOSUITE_PANDA.action_names:
        return None
    action = tuple(replace(f, key=akey, arm=None) for f in ROBOSUITE_PANDA.action)
    known = {f.key: f for f in ROBOSUITE_PANDA.obs}
    obs: list[Field] = []
    state = feature_names(features[skey]) if skey else None
    widths: dict[str, int] = {}
    for n in state or []:
        key = n.rpartition(".")[0]
        widths[key] = widths.get(key, 0) + 1
    for key, width in widths.items():
        if key in known and known[key].width == width:
            obs.append(replace(known[key], key=key, arm=None, low=(), high=()))
    return Embodiment(ROBOSUITE_PANDA.name, (), action, ROBOSUITE_PANDA.action_dim, tuple(obs), known=False,
                      source="column names as robosuite's Panda descriptor names them",
                      notes=(f"{why}; its columns are named as robosuite's Panda descriptor names them",))


def _openpi_franka(robot_type: str, features: Mapping[str, Any], akey: str, skey: str | None) -> Embodiment | None:
    width = int(features[akey]["shape"][0])
    arm = PANDA.arm("")
    if width == 7:  # LIBERO (openpi examples/libero/convert_libero_data_to_lerobot.py): delta eef + gripper (-1 open)
        lo3, hi3 = (-1.0,) * 3, (1.0,) * 3
        action = (Field(akey, "delta_pos", 0, 3, Unit.COMMAND, kind=ActionKind.DELTA_EEF_POS, low=lo3, high=hi3),
                  Field(akey, "delta_rot", 3, 6, Unit.COMMAND, kind=ActionKind.DELTA_EEF_ROT, low=lo3, high=hi3),
                  Field(akey, "gripper", 6, 7, Unit.COMMAND, kind=ActionKind.GRIPPER_BINARY, low=(-1.0,), high=(1.0,)))
        obs: tuple[Field, ...] = ()
        if skey and int(features[skey]["shape"][0]) == 8:  # eef pos 3, axis-angle 3, finger qpos 2
            obs = (Field(skey, "eef_pos", 0, 3, Unit.M, role=Role.EEF_POS),
                   Field(skey, "eef_axis_angle", 3, 6, Unit.RAD, role=Role.OTHER),
                   Field(skey, "fingers", 6, 8, Unit.M, role=Role.GRIPPER))
        return Embodiment("panda_libero", (arm,), action, 7, obs, source=f"openpi LIBERO conversion ({robot_type})")
    if width == 8:  # DROID (openpi examples/droid): joint velocity x 7 + absolute gripper position (0-1)
        action = (Field(akey, "joint_vel", 0, 7, Unit.RAD_PER_S, kind=ActionKind.JOINT_VEL),
                  Field(akey, "gripper", 7, 8, Unit.UNIT_INTERVAL, kind=ActionKind.GRIPPER_CONTINUOUS, low=(0.0,), high=(1.0,)))
        obs = ()
        if _width(features.get("joint_position")) == 7:
            obs += (Field("joint_position", "joints", 0, 7, Unit.RAD, role=Role.JOINT_POS),)
        if _width(features.get("gripper_position")) == 1:
            obs += (Field("gripper_position", "gripper", 0, 1, Unit.UNIT_INTERVAL, role=Role.GRIPPER, low=(0.0,), high=(1.0,)),)
        return Embodiment("franka_droid", (arm,), action, 8, obs, source=f"openpi DROID conversion ({robot_type})")
    return None


def embodiment_from_info(info: Mapping[str, Any], stats: Mapping[str, Any] | None = None, *, source: str = "dataset") -> Embodiment:
    """The :class:`Embodiment` of a LeRobot folder (``info``: its ``meta/info.json``; ``stats``:
    ``feature -> {"min": [...], "max": [...]}`` such as its ``meta/stats.json``).

    Raises :class:`~dq_embodiment.schema.FieldNotFound` when the folder has no action feature.
    """
    from dq_embodiment.schema import FieldNotFound

    raw = info.get("features")
    features: Mapping[str, Any] = raw if isinstance(raw, Mapping) else {}
    akey, skey = action_key(features), state_key(features)
    if akey is None:
        raise FieldNotFound(f"{source}: no action feature (looked for {list(ACTION_KEYS)}; features: {sorted(map(str, features))})")
    if _width(features[akey]) is None:
        raise FieldNotFound(f"{source}: feature {akey!r} is not a vector (shape {features[akey].get('shape') if isinstance(features[akey], Mapping) else features[akey]!r})")
    if skey is not None and _width(features[skey]) is None:
        skey = None  # a state that is not one vector: its columns are not read through the embodiment
    fps = info.get("fps")
    rate = float(fps) if isinstance(fps, (int, float)) and not isinstance(fps, bool) and fps > 0 else None
    robot_type = str(info.get("robot_type") or "").strip()
    emb: Embodiment | None = None
    if robot_type in ROBOT_TYPES:
        model, prefixes = ROBOT_TYPES[robot_type]
        keys = [akey, *([skey] if skey else [])]
        if model is VIPERX:
            unit, why = Unit.RAD, "joint units: rad (ALOHA)"
            grip_unit = Unit.UNIT_INTERVAL
        else:
            joint_cols = _joint_columns(model, prefixes, features[akey])
            unit, why = detect_joint_unit(stats, keys, joint_cols)
            grip_unit = Unit.RANGE_0_100
        laid = _lerobot_arms(model, prefixes, feature_names(features[akey]), int(features[akey]["shape"][0]), unit, grip_unit,
                             akey, _ACTION_KIND)
        if laid is not None:
            action, notes = laid
            obs: list[Field] = []
            if skey:
                s = _lerobot_arms(model, prefixes, feature_names(features[skey]), int(features[skey]["shape"][0]), unit,
                                  grip_unit, skey, _STATE_ROLE)
                if s is not None:
                    obs, more = s
                    notes += more
            arms, zero = _arms(model, prefixes, grip_unit)
            emb = Embodiment(model.name if len(prefixes) == 1 else f"bi_{model.name}", arms,
                             tuple(action), int(features[akey]["shape"][0]), tuple(obs),
                             source=f"LeRobot robot_type {robot_type!r}", notes=(why, *notes, zero))
    elif robot_type in ("panda", "franka", "fr3", "droid"):
        emb = _openpi_franka(robot_type, features, akey, skey)
    if emb is None:
        why = (f"robot unknown: robot_type {robot_type!r} is not one DQ ships" if robot_type and robot_type not in ROBOT_TYPES
               else "robot unknown: the folder has no robot_type" if not robot_type
               else f"robot unknown: the columns do not match {robot_type!r}'s layout")
        emb = _robosuite_named(features, akey, skey, why) or _generic(robot_type or "unknown", features, akey, skey, why)
    return emb.with_rate(rate)


def _joint_columns(model: ArmModel, prefixes: tuple[str, ...], spec: Mapping[str, Any]) -> list[int]:
    names = feature_names(spec)
    per_arm = [*model.joint_names, *([model.gripper] if model.gripper else [])]
    order = [f"{p}{n}" for p in prefixes for n in per_arm]
    index = {n.removesuffix(".pos"): i for i, n in enumerate(names)} if names else {n: i for i, n in enumerate(order)}
    return [index[f"{p}{n}"] for p in prefixes for n in model.joint_names if f"{p}{n}" in index]
