"""The atomic writers: the target is replaced whole or not at all, and no temporary file stays."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from dq_datasets.atomic import atomic_file, atomic_write_bytes, atomic_write_text


def test_a_write_replaces_the_target_and_leaves_nothing_beside_it(tmp_path: Path) -> None:
    target = tmp_path / "a.json"
    target.write_text("old")
    atomic_write_text(target, "new é", fsync=True)
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert target.read_bytes() == "new é".encode()
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert sorted(os.listdir(tmp_path)) == ["a.json", "b.bin"]


def test_a_failed_write_keeps_the_old_file_and_removes_the_temporary_one(tmp_path: Path) -> None:
    target = tmp_path / "table.csv"
    target.write_text("old")
    seen: list[Path] = []
    with pytest.raises(RuntimeError), atomic_file(target) as tmp:
        seen.append(tmp)
        tmp.write_text("half")
        raise RuntimeError("writer died")
    assert target.read_text() == "old"
    assert seen[0].parent == tmp_path and seen[0].name.startswith(".table.csv.dq-tmp-")
    assert os.listdir(tmp_path) == ["table.csv"]
