"""The README's content digests are what a fresh collection gives here: a user's copy of the
default data can be checked against them. The suite's small square-mh set (4 demos per operator)
is collected fresh every session; the demo set (`dq demo`: 2 per operator) is its first two demos
of each operator (a larger collection extends a smaller one, operator by operator)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import dq_numerics
from dq_datasets.hdf5 import RobomimicReader
from dq_study.identity import dataset_digest, demo_digests, selection_digest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not dq_numerics.pin().pinned, reason=f"kernels not pinned: {dq_numerics.pin().reason}")


def readme_digest(command: str) -> str:
    """The sha256 of the README's digest table row whose command cell is ``command``."""
    for line in (ROOT / "README.md").read_text().splitlines():
        cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[1] == command and re.fullmatch(r"[0-9a-f]{64}", cells[3]):
            return cells[3]
    raise AssertionError(f"README has no digest row for {command!r}")


def test_a_fresh_collection_has_the_readme_digests(collected_mh):
    path, _ = collected_mh
    assert dataset_digest(path) == readme_digest("dq collect --preset square-mh --episodes-per-operator 4")
    digests = demo_digests(path)
    with RobomimicReader(path) as r:
        operator = {d: r.metadata(d)["operator"] for d in r.demos()}
    first_two: list[str] = []
    for op in dict.fromkeys(operator.values()):
        first_two += [digests[d] for d in [d for d in operator if operator[d] == op][:2]]
    assert selection_digest(first_two) == readme_digest("dq demo")
