"""Malformed files, locking between processes, and a writer killed with SIGKILL mid-run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from dq_datasets.hdf5 import RobomimicReader, RobomimicWriter
from dq_datasets.schema import DatasetLockedError, EpisodeRecord, MalformedDatasetError
from tests.h5nodes import h5_dataset

ROOT = Path(__file__).resolve().parents[2]
ENV_ARGS = {"env_name": "NutAssemblySquare", "type": 1, "env_kwargs": {}}


def episode(T: int = 5, seed: int = 0) -> EpisodeRecord:
    rng = np.random.default_rng(seed)
    return EpisodeRecord(obs={"object": rng.normal(size=(T, 14))}, actions=rng.normal(size=(T, 7)),
                         rewards=np.zeros(T), dones=np.zeros(T, dtype=np.int64))  # fmt: skip


def good_file(path: Path, n: int = 2) -> Path:
    with RobomimicWriter(path, ENV_ARGS) as w:
        for i in range(n):
            w.add_episode(episode(5, i))
    return path


def _edit(path: Path, fn: Callable[[h5py.File], object]) -> Path:
    with h5py.File(path, "r+") as f:
        fn(f)
    return path


def _no_data(f: h5py.File) -> None:
    del f["data"]


def _no_actions(f: h5py.File) -> None:
    del f["data/demo_1/actions"]


def _short_rewards(f: h5py.File) -> None:
    del f["data/demo_1/rewards"]
    f["data/demo_1/rewards"] = np.zeros(4)


def _short_obs(f: h5py.File) -> None:
    del f["data/demo_0/obs/object"]
    f["data/demo_0/obs/object"] = np.zeros((6, 14))


def _bad_num_samples(f: h5py.File) -> None:
    f["data/demo_1"].attrs["num_samples"] = 9


def _foo(f: h5py.File) -> None:
    f.create_group("data/foo")


def _bad_mask(f: h5py.File) -> None:
    f["mask/train"] = np.array(["demo_0", "demo_7"], dtype="S")


# (case, edit, what to call on the reader, substrings the message must hold)
LAZY_CASES = [
    ("no_actions", _no_actions, lambda r: r.num_samples("demo_1"), ["demo_1", "'actions'", "missing"]),
    ("short_rewards", _short_rewards, lambda r: r.episode("demo_1"), ["demo_1", "'rewards'", "length 4 != 5"]),
    ("short_obs", _short_obs, lambda r: r.array("demo_0", "actions"), ["demo_0", "'obs/object'", "length 6"]),
    ("num_samples", _bad_num_samples, lambda r: r.num_samples("demo_1"), ["demo_1", "'@num_samples'", "9 != 5"]),
    ("bad_mask", _bad_mask, lambda r: r.mask("train"), ["'mask/train'", "demo_7"]),
    ("bad_env_args", lambda f: f["data"].attrs.modify("env_args", "{not json"), lambda r: r.env_args, ["'@env_args'", "JSON"]),
]


@pytest.mark.parametrize("case,edit,call,parts", LAZY_CASES, ids=[c[0] for c in LAZY_CASES])
def test_malformed_demo_raises_naming_file_demo_field(tmp_path: Path, case, edit, call, parts) -> None:
    path = _edit(good_file(tmp_path / f"{case}.hdf5"), edit)
    with RobomimicReader(path) as r:
        with pytest.raises(MalformedDatasetError) as info:
            call(r)
        for part in [str(path), *parts]:
            assert part in str(info.value), (part, str(info.value))
        with pytest.raises(MalformedDatasetError) as all_info:
            r.validate()
        assert len(all_info.value.problems) >= 1 and str(path) in all_info.value.problems[0]


@pytest.mark.parametrize("edit,parts", [(_no_data, ["'data'", "no /data"]), (_foo, ["'data/foo'", "demo_<int>"])])
def test_malformed_structure_raises_on_open(tmp_path: Path, edit, parts) -> None:
    path = _edit(good_file(tmp_path / "a.hdf5"), edit)
    with pytest.raises(MalformedDatasetError) as info:
        RobomimicReader(path)
    for part in [str(path), *parts]:
        assert part in str(info.value)


def test_validate_collects_every_problem(tmp_path: Path) -> None:
    path = good_file(tmp_path / "a.hdf5", n=3)
    for fn in (_no_actions, _short_obs, _bad_mask):
        _edit(path, fn)
    _edit(path, lambda f: h5_dataset(f, "data/demo_2/actions").__setitem__((0, 0), np.nan))
    with RobomimicReader(path) as r:
        problems = r.validate(strict=False)
    text = " | ".join(problems)
    assert "'demo_1', field 'actions'" in text and "'obs/object'" in text and "mask/train" in text
    assert "'demo_2', field 'actions': contains NaN" in text and "@total" in text


def test_truncated_and_garbage_files(tmp_path: Path) -> None:
    path = good_file(tmp_path / "t.hdf5", n=4)
    with open(path, "r+b") as fh:
        fh.truncate(path.stat().st_size // 2)
    with pytest.raises(MalformedDatasetError, match="truncated") as info:
        RobomimicReader(path)
    assert str(path) in str(info.value) and isinstance(info.value.__cause__, OSError)
    junk = tmp_path / "junk.hdf5"
    junk.write_bytes(b"not an hdf5 file" * 10)
    with pytest.raises(MalformedDatasetError, match="junk.hdf5"):
        RobomimicReader(junk)
    with pytest.raises(FileNotFoundError):
        RobomimicReader(tmp_path / "missing.hdf5")


def test_half_written_demo_is_skipped_then_repaired(tmp_path: Path) -> None:
    path = good_file(tmp_path / "a.hdf5", n=2)
    _edit(path, lambda f: f.create_dataset("data/demo_2/actions", data=np.zeros((3, 7))))  # no @dq_complete
    with RobomimicReader(path) as r:
        assert r.demos() == ["demo_0", "demo_1"] and r.incomplete_demos() == ["demo_2"]
        assert r.validate(strict=False) and r.total == 10
    with RobomimicWriter(path, None, mode="a") as w:
        assert w.repaired == ["demo_2"] and w.total == 10
        assert w.add_episode(episode(4)) == "demo_2"
    with RobomimicReader(path) as r:
        assert r.validate() == [] and r.total == 14


HOLDER = """
import sys
from dq_datasets.hdf5 import RobomimicWriter
w = RobomimicWriter(sys.argv[1], None, mode="a")
print("ready", flush=True)
sys.stdin.readline()
w.close()
"""

KILLED = """
import sys, numpy as np
from dq_datasets.hdf5 import RobomimicWriter
from dq_datasets.schema import EpisodeRecord
rng = np.random.default_rng(0)
with RobomimicWriter(sys.argv[1], {"env_name": "NutAssemblySquare"}, mode="a") as w:
    for i in range(100000):
        T = 40 + i % 17
        obs = {f"k{j}": rng.normal(size=(T + 1, 7)) for j in range(8)}
        ep = EpisodeRecord(obs={k: v[:-1] for k, v in obs.items()}, next_obs={k: v[1:] for k, v in obs.items()},
                           actions=rng.normal(size=(T, 7)), rewards=np.zeros(T), dones=np.zeros(T),
                           states=rng.normal(size=(T, 45)), metadata={"i": i})
        print(w.add_episode(ep), T, flush=True)
"""


def _spawn(code: str, path: Path) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code), str(path)], cwd=ROOT, env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)  # fmt: skip


def test_file_open_by_another_process_is_locked(tmp_path: Path) -> None:
    path = good_file(tmp_path / "a.hdf5")
    proc = _spawn(HOLDER, path)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        with pytest.raises(DatasetLockedError, match="a.hdf5"):
            RobomimicWriter(path, None, mode="a")
        with pytest.raises(DatasetLockedError, match="another process"):
            RobomimicReader(path)
    finally:
        proc.communicate("\n", timeout=20)
    with RobomimicWriter(path, None, mode="a") as w:  # lock released with the other process
        assert w.add_episode(episode()) == "demo_2"


@pytest.mark.parametrize("after", [1, 4])
def test_sigkill_mid_run_keeps_finished_episodes(tmp_path: Path, after: int) -> None:
    path = tmp_path / "killed.hdf5"
    proc = _spawn(KILLED, path)
    finished: dict[str, int] = {}
    assert proc.stdout is not None
    while len(finished) < after:
        line = proc.stdout.readline().split()
        assert line, "writer subprocess died early"
        finished[line[0]] = int(line[1])
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=20)
    assert proc.returncode == -signal.SIGKILL
    with RobomimicReader(path) as r:  # readable as left by the crash
        assert set(finished) <= set(r.demos())
        for demo, T in finished.items():
            assert r.num_samples(demo) == T and r.episode(demo).metadata["i"] == int(demo[5:])
    with RobomimicWriter(path, None, mode="a") as w:  # repair on reopen
        stuck = w.unrepairable
    with RobomimicReader(path) as r:
        assert set(finished) <= set(r.demos())
        assert r.total == sum(r.num_samples(d) for d in r.demos())
        assert [p for p in r.validate(strict=False) if "@dq_complete" not in p] == []
        assert r.incomplete_demos() == stuck
