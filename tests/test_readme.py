"""The README's Python examples run as they stand, in order, sharing their names (as a reader
typing them into one session would), on a small collected ``datasets/square_mh.hdf5``; and they
import only from the packages' top level."""

from __future__ import annotations

import doctest
import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"```python\n(.*?)```", re.S)
SUBMODULE_IMPORT = re.compile(r"^>>> from (dq_\w+)\.[\w.]+ import|^>>> import (dq_\w+)\.", re.M)


def _blocks() -> list[str]:
    return BLOCK.findall((ROOT / "README.md").read_text())


def test_every_python_block_is_an_example_importing_from_package_tops() -> None:
    blocks = _blocks()
    assert len(blocks) >= 6
    assert all(b.lstrip().startswith(">>>") for b in blocks), "a README python block that does not run as a doctest"
    assert SUBMODULE_IMPORT.findall("\n".join(blocks)) == []


def test_the_examples_run(collected_mh: tuple[Path, object], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "datasets").mkdir()
    shutil.copyfile(collected_mh[0], tmp_path / "datasets" / "square_mh.hdf5")
    monkeypatch.chdir(tmp_path)
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    parser = doctest.DocTestParser()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    globs: dict = {}
    try:
        for i, block in enumerate(_blocks()):
            test = parser.get_doctest(block, globs, f"README.md python block {i + 1}", "README.md", 0)
            runner.run(test, clear_globs=False)
            globs = test.globs
    finally:
        torch.set_num_threads(threads)
    result = runner.summarize(verbose=False)
    assert result.failed == 0 and result.attempted > 30
