"""Dataset recipes: the presets packaged with the operators (:mod:`dq_envs.operators.roster`;
``datasets/*.toml`` is the user-facing copy, kept identical by a test), or any recipe path.
Read and checked with :mod:`dq_config` (every problem at once, as ``file:line: key: message``);
the ``[[operators]]`` tables become the roster's :class:`~dq_envs.operators.roster.OperatorSlot` s.

A recipe's ``env_id`` must be a DQ env whose task has scripted operators
(:data:`dq_envs.operators.roster.SCRIPTED_TASKS`); others are refused when the recipe loads.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from dq_config import Checker, ConfigProblems, ConfigUnreadable, Problem, parse_toml, read_toml

from dq_envs.operators.roster import (
    SCRIPTED_TASKS,
    OperatorSlot,
    RecipeNotFound,
    parse_operators,
    preset_names,
    preset_text,
)
from dq_errors import InvalidArgument

__all__ = ["OperatorSlot", "Recipe", "RecipeError", "RecipeNotFound", "RecipeUnreadable", "load_recipe", "preset_names", "preset_text"]


class RecipeError(ConfigProblems):
    """A recipe file that cannot be used (the message names the file and every problem)."""

    what = "recipe"


class RecipeUnreadable(RecipeError, ConfigUnreadable):
    """A recipe file that cannot be read or is not valid TOML (UTF-8): unreadable input, like a corrupt dataset."""


@dataclass(frozen=True)
class Recipe:
    name: str
    env_id: str
    max_episode_steps: int
    episodes_per_operator: int
    operators: tuple[OperatorSlot, ...]
    valid_fraction: float = 0.1
    size_percents: tuple[int, ...] = (20, 50)
    version: int = 1  # the recipe's `version`: bumped when the operator model changes

    def scaled(self, episodes_per_operator: int | None) -> Recipe:
        if episodes_per_operator is None:
            return self
        if episodes_per_operator < 1:
            raise InvalidArgument(f"episodes_per_operator must be >= 1, got {episodes_per_operator}")
        return dataclasses.replace(self, episodes_per_operator=int(episodes_per_operator))

    @property
    def total_episodes(self) -> int:
        return self.episodes_per_operator * len(self.operators)

    def fingerprint(self) -> str:
        """A short hash of everything that decides the episodes (not the per-operator count)."""
        d = dataclasses.asdict(self)
        d.pop("episodes_per_operator")
        if d["version"] == 1:  # version 1 recipes had no version: keep their fingerprints
            d.pop("version")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _env_problem(env_id: str) -> str | None:
    """Why ``env_id`` cannot be collected from (not a DQ env, or a task without operators)."""
    import gymnasium as gym

    import dq_envs

    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        return f"env_id {env_id!r} is not a registered env (DQ envs: {list(dq_envs.ENV_IDS)})"
    task = (spec.kwargs or {}).get("task")
    if task not in SCRIPTED_TASKS:
        return f"env_id {env_id!r}: task {task!r} has no scripted operator (tasks with operators: {list(SCRIPTED_TASKS)})"
    return None


def load_recipe(name_or_path: str | Path) -> Recipe:
    """Load a preset by name (``"square-mh"``) or a recipe file by path; validate it."""
    path = Path(name_or_path)
    if not path.suffix and not path.is_file():
        where, text = f"preset {name_or_path}", preset_text(str(name_or_path))
        raw = parse_toml(text, where, error=RecipeUnreadable)
    elif not path.is_file():
        raise RecipeNotFound(f"recipe {name_or_path!r} not found (presets: {preset_names()})")
    else:
        where = str(path)
        text, raw = read_toml(path, error=RecipeUnreadable)
    c = Checker(text)
    env_id = c.take(raw, (), "env_id", str)
    if env_id is not None and (why := _env_problem(env_id)):
        c.add(("env_id",), why)
    name = c.take(raw, (), "name", str)
    steps = c.positive(raw, (), "max_episode_steps")
    per_operator = c.positive(raw, (), "episodes_per_operator")
    tables = c.take(raw, (), "operators", list)
    slots, slot_problems = parse_operators(tables or [])
    c.problems += [Problem(("operators",), why, c.line(("operators",))) for why in slot_problems]
    vf = c.take(raw, (), "valid_fraction", (int, float), 0.1)
    if not 0 <= vf < 1:
        c.add(("valid_fraction",), f"must be in [0, 1), got {vf!r}")
    sizes = c.take(raw, (), "size_percents", list, [20, 50])
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in sizes):
        c.add(("size_percents",), f"expected a list of integers, got {sizes!r}")
    version = c.take(raw, (), "version", int, 1)
    if c.problems:
        raise RecipeError(where, c.problems)
    return Recipe(
        name=name,
        env_id=env_id,  # type: ignore[arg-type] - checked above
        max_episode_steps=steps,
        episodes_per_operator=per_operator,
        operators=tuple(slots),
        valid_fraction=float(vf),
        size_percents=tuple(sizes),
        version=version,
    )
