"""Dataset recipes: TOML files in the repository's ``datasets/`` folder (``square-mh.toml``,
``square-ph.toml``), or any path. Parsed with the standard library's ``tomllib``."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

from dq_envs.operators import TIERS

__all__ = ["RECIPE_DIR", "OperatorSlot", "Recipe", "load_recipe", "preset_names"]

RECIPE_DIR = Path(__file__).resolve().parents[1] / "datasets"


@dataclass(frozen=True)
class OperatorSlot:
    """One operator of a recipe: robomimic names it ``<tier>_operator_<index>`` (index from 1)."""

    tier: str
    index: int
    position: int  # 0-based position in the recipe: part of the operator's seed

    @property
    def name(self) -> str:
        return f"{self.tier}_operator_{self.index}"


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
            raise ValueError(f"episodes_per_operator must be >= 1, got {episodes_per_operator}")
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


def preset_names() -> list[str]:
    return sorted(p.stem for p in RECIPE_DIR.glob("*.toml"))


def load_recipe(name_or_path: str | Path) -> Recipe:
    """Load a preset by name (``"square-mh"``) or a recipe file by path; validate it."""
    path = Path(name_or_path)
    if not path.suffix:
        path = RECIPE_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise FileNotFoundError(f"recipe {name_or_path!r} not found (presets: {preset_names()})")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from exc
    problems = []
    for key in ("name", "env_id", "max_episode_steps", "episodes_per_operator", "operators"):
        if key not in raw:
            problems.append(f"missing {key!r}")
    slots: list[OperatorSlot] = []
    for i, op in enumerate(raw.get("operators", [])):
        tier, count = op.get("tier"), op.get("count", 1)
        if tier not in TIERS:
            problems.append(f"operators[{i}].tier {tier!r} not one of {list(TIERS)}")
            continue
        if not isinstance(count, int) or count < 1:
            problems.append(f"operators[{i}].count must be a positive integer, got {count!r}")
            continue
        done = sum(s.tier == tier for s in slots)
        slots.extend(OperatorSlot(tier, done + k + 1, len(slots) + k) for k in range(count))
    vf = raw.get("valid_fraction", 0.1)
    if not (isinstance(vf, (int, float)) and 0 <= vf < 1):
        problems.append(f"valid_fraction must be in [0, 1), got {vf!r}")
    if problems:
        raise ValueError(f"{path}: " + "; ".join(problems))
    return Recipe(
        name=str(raw["name"]),
        env_id=str(raw["env_id"]),
        max_episode_steps=int(raw["max_episode_steps"]),
        episodes_per_operator=int(raw["episodes_per_operator"]),
        operators=tuple(slots),
        valid_fraction=float(vf),
        size_percents=tuple(int(p) for p in raw.get("size_percents", (20, 50))),
        version=int(raw.get("version", 1)),
    )
