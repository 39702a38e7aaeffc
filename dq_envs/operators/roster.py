"""Operator rosters: who collects a dataset, as robomimic names them, and each operator's seed.

A collection preset (``presets/<name>.toml``, packaged here and read through
``importlib.resources``; ``datasets/*.toml`` is the user-facing copy) lists its operators as
``[[operators]] tier = ... count = ...`` tables. The roster numbers them the way robomimic's MH
files do (``better_operator_1``, ``better_operator_2``, ...) and gives each a position; an
operator's personality is a pure function of ``(dataset seed, position)``
(:func:`operator_seed`, :func:`slot_profile`), so ``scripted:better_operator_1`` is the same
person in every process. The rest of a preset (env, horizon, sizes) is the collection's business
(``dq_collect.recipe``).

>>> [s.name for s in preset_roster("square-mh")][:3]
['better_operator_1', 'better_operator_2', 'okay_operator_1']
>>> default_preset("proficient"), default_preset("okay")
('square-ph', 'square-mh')
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from dq_config import parse_toml
from dq_envs.operators.profiles import TIERS, OperatorProfile, sample_operator
from dq_errors import NotFound, UnreadableInput

__all__ = [
    "SCRIPTED_TASKS",
    "OperatorSlot",
    "RecipeNotFound",
    "default_preset",
    "operator_seed",
    "parse_operators",
    "preset_names",
    "preset_roster",
    "preset_text",
    "slot_profile",
]

#: Tasks that have scripted operators; collection recipes for other tasks are refused.
SCRIPTED_TASKS: tuple[str, ...] = ("Square",)

_PRESETS = resources.files("dq_envs.operators") / "presets"
_OPERATOR_STREAM = 1


class RecipeNotFound(NotFound, FileNotFoundError):
    """No preset of that name and no recipe file at that path."""


@dataclass(frozen=True)
class OperatorSlot:
    """One operator of a recipe: robomimic names it ``<tier>_operator_<index>`` (index from 1)."""

    tier: str
    index: int
    position: int  # 0-based position in the recipe: part of the operator's seed

    @property
    def name(self) -> str:
        return f"{self.tier}_operator_{self.index}"


def operator_seed(dataset_seed: int, position: int) -> int:
    """The personality seed of the operator at ``position`` in a dataset of seed ``dataset_seed``."""
    return int(np.random.SeedSequence([dataset_seed, _OPERATOR_STREAM, position]).generate_state(1)[0])


def slot_profile(slot: OperatorSlot, dataset_seed: int) -> OperatorProfile:
    """The personality of ``slot`` in the dataset of seed ``dataset_seed``."""
    return sample_operator(slot.tier, operator_seed(dataset_seed, slot.position), slot.index)  # type: ignore[arg-type]


def parse_operators(tables: Sequence[Any]) -> tuple[tuple[OperatorSlot, ...], list[str]]:
    """The slots of a recipe's ``[[operators]]`` tables, and every problem found in them."""
    problems: list[str] = []
    slots: list[OperatorSlot] = []
    for i, op in enumerate(tables):
        if not isinstance(op, dict):
            problems.append(f"operators[{i}] must be a table (tier = ..., count = ...), got {op!r}")
            continue
        tier, count = op.get("tier"), op.get("count", 1)
        if tier not in TIERS:
            problems.append(f"operators[{i}].tier {tier!r} not one of {list(TIERS)}")
            continue
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            problems.append(f"operators[{i}].count must be a positive integer, got {count!r}")
            continue
        done = sum(s.tier == tier for s in slots)
        slots.extend(OperatorSlot(tier, done + k + 1, len(slots) + k) for k in range(count))
    return tuple(slots), problems


def preset_names() -> list[str]:
    """Names of the packaged presets (``square-mh``, ``square-ph``)."""
    return sorted(p.name[: -len(".toml")] for p in _PRESETS.iterdir() if p.name.endswith(".toml"))


def preset_text(name: str) -> str:
    """The TOML text of packaged preset ``name``."""
    res = _PRESETS / f"{name}.toml"
    if not res.is_file():
        raise RecipeNotFound(f"recipe {name!r} not found (presets: {preset_names()})")
    return res.read_text()


def preset_roster(name: str) -> tuple[OperatorSlot, ...]:
    """The operators of packaged preset ``name``."""
    table = parse_toml(preset_text(name), f"packaged preset {name!r}")  # not TOML: ConfigUnreadable (reinstall)
    slots, problems = parse_operators(table.get("operators", []))
    if problems:  # the packaged presets are checked by the test suite; a broken install lands here
        raise UnreadableInput(f"packaged preset {name!r} is broken (reinstall DQ): {'; '.join(problems)}")
    return slots


def default_preset(tier: str) -> str:
    """The first packaged preset (by name) with an operator of ``tier``."""
    for name in preset_names():
        if any(s.tier == tier for s in preset_roster(name)):
            return name
    raise RecipeNotFound(f"no packaged preset has a {tier!r} operator (presets: {preset_names()})")
