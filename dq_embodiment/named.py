"""Arms, joints, grippers and hands read from column names alone: the layout of a robot DQ has no
descriptor of, and the arm prefixes of a known robot whose columns are not named as LeRobot names them.

Each column name is read as ``<arm prefix><rest>`` (:func:`parse_columns`):

* arm prefixes: ``left`` / ``right`` (``left_``, ``left.``, ``left_arm_``), numbered arms
  (``arm1_``, ``arm_2.``), and ``l_`` / ``r_`` where a feature has both (Reachy 2's LeRobot
  names); ``hand`` after the prefix (``left_hand.``, ``r_hand_``) marks that arm's hand;
* a column whose name holds ``gripper`` is a gripper; ``*.pos`` and numbered joints (``j1``,
  ``joint_3``, with or without ``.pos``) are joint positions; anything else is ``other``.

An arm's joints are its first run of joint columns (the schema's fields are column runs, and the
metrics read one joint field per arm); a later joint run with the same prefix (Reachy 2's
antennas after both arms), and joints without a prefix beside prefixed arms (a neck), are joint
fields of no arm. A hand is one field of its arm, kind ``OTHER`` in the action and role
``GRIPPER`` in the state, and not the arm's joints: per-arm joint metrics stay those of the arm's
own joints, and no open/close count is made of a many-jointed hand. An arm's joints are the
state's where the state names them (what was measured), else the action's.

>>> [(c.arm, c.hand, c.what) for c in parse_columns(["left.joint_1.pos", "left_hand.joint_1.pos", "arm2_j6", "x.vel"])]
[('left', False, 'joint'), ('left', True, 'joint'), ('arm2', False, 'joint'), ('', False, 'other')]
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from dq_embodiment.schema import ActionKind, Arm, Embodiment, Field, Joint, Role

__all__ = ["Column", "Run", "parse_columns", "column_runs", "generic_embodiment"]

_PREFIX = re.compile(r"^(left|right|arm_?\d+|l|r)(?:[_.]?(arm|hand))?[_.](?=.)", re.IGNORECASE)
_NUMBERED = re.compile(r"(?:^|[_.])(?:j|joint)_?\d+$", re.IGNORECASE)
_SHORT = ("l", "r")


@dataclass(frozen=True)
class Column:
    """One column's reading: ``arm`` the prefix's arm label (``""``: no prefix), ``hand`` whether
    the prefix names that arm's hand, ``what`` ``joint`` / ``gripper`` / ``other``."""

    name: str
    arm: str
    hand: bool
    what: str


@dataclass(frozen=True)
class Run:
    """Columns ``[start, stop)`` of one feature read alike (same prefix, hand or not, same ``what``)."""

    start: int
    stop: int
    arm: str
    hand: bool
    what: str
    names: tuple[str, ...]


def parse_columns(names: Sequence[str]) -> list[Column]:
    """Each name's arm prefix, hand mark and kind (``l_`` / ``r_`` count only where both occur)."""
    matches = [_PREFIX.match(n) for n in names]
    short = {m.group(1).lower() for m in matches if m and m.group(1).lower() in _SHORT}
    out = []
    for n, m in zip(names, matches):
        arm, hand = "", False
        if m and (m.group(1).lower() not in _SHORT or short == set(_SHORT)):
            arm, hand = m.group(1).lower(), (m.group(2) or "").lower() == "hand"
        base = n.removesuffix(".pos")
        what = "gripper" if "gripper" in n.lower() else "joint" if n.endswith(".pos") or _NUMBERED.search(base) else "other"
        out.append(Column(n, arm, hand, what))
    return out


def column_runs(names: Sequence[str]) -> list[Run]:
    """Contiguous columns read alike; a gripper column is a run of its own, a hand one run whatever its columns hold."""
    cols = parse_columns(names)
    runs: list[Run] = []
    i = 0
    while i < len(cols):
        c = cols[i]
        what = "hand" if c.hand else c.what
        j = i + 1
        while j < len(cols) and what != "gripper" and cols[j].arm == c.arm and cols[j].hand == c.hand \
                and ("hand" if cols[j].hand else cols[j].what) == what:
            j += 1
        runs.append(Run(i, j, c.arm, c.hand, what, tuple(names[i:j])))
        i = j
    return runs


def _label(run: Run) -> str:
    if run.what == "hand":
        return f"{run.arm}_hand" if run.arm else "hand"
    if run.stop - run.start == 1:
        return run.names[0]
    return f"{run.arm + '_' if run.arm else ''}{'joints' if run.what == 'joint' else 'other'}"


def _span(names: Sequence[str]) -> str:
    return names[0] if len(names) == 1 else f"{names[0]}..{names[-1]}"


def generic_embodiment(name: str, action: tuple[str, int, list[str] | None], state: tuple[str, int, list[str] | None] | None,
                       known_note: str) -> Embodiment:
    """The embodiment of ``action`` / ``state`` (each ``(key, width, names or None)``) from the
    names alone (``known=False``); ``known_note`` says why the robot is unknown and comes first in
    the notes, followed by what the names were read as."""
    notes = [known_note]
    specs = [(action, True), *([(state, False)] if state else [])]
    runs = {key: column_runs(names) if names is not None else None for (key, _, names), _ in specs}
    for (key, width, names), _ in specs:
        if names is None:
            notes.append(f"{key}: info.json names none of its {width} columns, so they are one field of unknown meaning")
    joint_runs = [r for rs in runs.values() if rs for r in rs if r.what == "joint"]
    prefixed = any(r.arm for r in joint_runs)
    labels = list(dict.fromkeys(r.arm for r in joint_runs if r.arm or not prefixed))

    hands: list[Field] = []
    strays: list[Field] = []

    def fields(key: str, width: int, is_action: bool) -> tuple[list[Field], dict[str, Field]]:
        rs = runs[key]
        if rs is None:
            one = Field(key, key, 0, width, kind=ActionKind.OTHER) if is_action else Field(key, key, 0, width, role=Role.OTHER)
            return [one], {}
        out: list[Field] = []
        arm_joints: dict[str, Field] = {}
        for r in rs:
            owner = r.what == "joint" and r.arm in labels and r.arm not in arm_joints
            # a joint run apart from the arm's own, or without a prefix beside prefixed arms, is of no arm
            arm = (r.arm or None) if r.arm in labels and (r.what != "joint" or owner) else None
            if is_action:
                kind = {"gripper": ActionKind.GRIPPER_CONTINUOUS, "joint": ActionKind.ABS_JOINT_POS}.get(r.what, ActionKind.OTHER)
                f = Field(key, _label(r), r.start, r.stop, names=r.names, kind=kind, arm=arm)
            else:
                role = {"gripper": Role.GRIPPER, "hand": Role.GRIPPER, "joint": Role.JOINT_POS}.get(r.what, Role.OTHER)
                f = Field(key, _label(r), r.start, r.stop, names=r.names, role=role, arm=arm)
            if owner:
                arm_joints[r.arm] = f
            elif r.what == "joint":
                strays.append(f)
            if r.what == "hand":
                hands.append(f)
            out.append(f)
        return out, arm_joints

    (akey, awidth, _), skey = action, state[0] if state else None
    act, act_joints = fields(akey, awidth, True)
    obs, obs_joints = fields(skey, state[1], False) if state and skey else ([], {})
    arms = []
    for label in labels:
        a, s = act_joints.get(label), obs_joints.get(label)
        own = s or a
        if own is None:
            continue
        arms.append(Arm(label, tuple(Joint(n) for n in own.names)))
        who = f"arm {label!r}" if label else "the arm"
        if a is not None and s is not None and a.names != s.names:
            notes.append(f"{who}: the action's {a.width} joint columns ({_span(a.names)}) are not the state's {s.width} "
                         f"({_span(s.names)}): its joints are the state's; the action's joint field is read as commands "
                         "in a layout of their own, not column for column the state's")
    seen = {(f.name, f.arm): f for f in hands}  # a hand in the action and the state is named once
    if seen:
        which = ", ".join(f"{f.name} ({f.width} columns{f', arm {f.arm!r}' if f.arm else ', no arm'})" for f in seen.values())
        notes.append(f"hands: {which}: one field each (action kind other, state role gripper), not an arm's joints: "
                     "per-arm joint metrics are the arm's own joints'; a many-jointed hand gets no open/close count")
    stray = list(dict.fromkeys(_span(f.names) for f in strays))
    if stray:
        notes.append(f"{', '.join(stray)}: joint columns apart from an arm's own run, or without an arm prefix beside "
                     "prefixed arms: joints of no arm")
    return Embodiment(name, tuple(arms), tuple(act), awidth, tuple(obs), known=False,
                      source="the dataset's feature names", notes=tuple(notes))
