"""The operator tiers differ the way human tiers do, measurably (a small square-mh, real sim)."""

from __future__ import annotations

import numpy as np
import pytest

from dq_datasets import open_dataset

PER_OPERATOR = 4  # tests/conftest.py's collected_mh


@pytest.fixture(scope="module")
def small_mh(collected_mh):
    path, summary = collected_mh
    return open_dataset(path), summary


def test_tiers_ordered(small_mh):
    view, summary = small_mh
    t = view.table(metrics=True)
    assert len(t) == 6 * PER_OPERATOR
    by = t.groupby("tier")
    length = by["length"].mean()
    assert length["worse"] > length["okay"] > length["better"], length.to_dict()
    change = by["smooth_action"].mean()  # seed 001 eq. 4: mean action-change magnitude
    assert change["worse"] > change["better"], change.to_dict()
    grip = by["gripper_transitions"].mean()
    assert grip["worse"] >= grip["better"], grip.to_dict()
    rates = {o.tier: [] for o in summary.operators}
    for o in summary.operators:
        rates[o.tier].append(o.success_rate)
    assert np.mean(rates["worse"]) > 0.5, rates  # worse operators still succeed in most attempts


def test_length_separates_tiers(small_mh):
    view, _ = small_mh
    k = len(view) // 3
    shortest = view.bottom("length", k).table()["tier"]
    longest = view.top("length", k).table()["tier"]
    assert (shortest == "better").mean() >= 0.6, shortest.tolist()
    assert (longest == "worse").mean() >= 0.6, longest.tolist()

