"""robomimic filter keys for a collected set (names as robomimic's MH/PH files use them).

Tier keys (``better``, ``okay``, ``worse``) and their unions (``worse_okay``, ``worse_better``,
``okay_better``) when those tiers are present, per operator ``<tier>_operator_<k>``, a seeded 90/10
``train``/``valid`` split, and size keys ``<p>_percent`` (a seeded random p % subset) with their own
``<p>_percent_train``/``_valid`` splits, as in robomimic's low-data experiments.
"""

from __future__ import annotations

import itertools

import numpy as np

from dq_collect.recipe import Recipe

__all__ = ["collection_masks", "split_train_valid"]

MH_TIERS = ("worse", "okay", "better")


def _ordered(names) -> list[str]:
    return sorted(set(names), key=lambda n: int(n[5:]))


def split_train_valid(names: list[str], valid_fraction: float, rng: np.random.Generator) -> tuple[list[str], list[str]]:
    """Seeded split: ``round(valid_fraction * n)`` validation demos (at least 1 when n > 1)."""
    names = _ordered(names)
    n_valid = int(round(valid_fraction * len(names)))
    if valid_fraction > 0 and len(names) > 1:
        n_valid = max(1, n_valid)
    perm = rng.permutation(len(names))
    valid = {names[i] for i in perm[:n_valid]}
    return [n for n in names if n not in valid], [n for n in names if n in valid]


def collection_masks(recipe: Recipe, names_by_operator: dict[str, list[str]], seed: int) -> dict[str, list[str]]:
    masks: dict[str, list[str]] = {}
    by_tier: dict[str, list[str]] = {}
    for slot in recipe.operators:
        names = _ordered(names_by_operator.get(slot.name, []))
        masks[slot.name] = names
        by_tier.setdefault(slot.tier, []).extend(names)
    present = [t for t in MH_TIERS if t in by_tier]
    for t in present:
        masks[t] = _ordered(by_tier[t])
    for a, b in itertools.combinations(present, 2):
        masks[f"{a}_{b}"] = _ordered(by_tier[a] + by_tier[b])
    everything = _ordered(n for names in names_by_operator.values() for n in names)
    rng = np.random.default_rng([seed, 0x3A5C])
    masks["train"], masks["valid"] = split_train_valid(everything, recipe.valid_fraction, rng)
    for p in recipe.size_percents:
        k = max(1, int(round(len(everything) * p / 100)))
        subset = _ordered(everything[i] for i in rng.permutation(len(everything))[:k])
        masks[f"{p}_percent"] = subset
        masks[f"{p}_percent_train"], masks[f"{p}_percent_valid"] = split_train_valid(subset, recipe.valid_fraction, rng)
    return {k: v for k, v in masks.items() if v}
