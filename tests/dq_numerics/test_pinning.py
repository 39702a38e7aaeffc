"""The same seed gives the same bytes whatever kernels this CPU would pick.

Each ``dq`` command runs in a fresh process under a setting that makes a library pick another
CPU's kernels (``OPENBLAS_CORETYPE``, ``NPY_DISABLE_CPU_FEATURES``, ``ATEN_CPU_CAPABILITY``,
``MKL_CBWR``, ``ONEDNN_MAX_CPU_ISA``), as a user's machine would by default, and with 1 and 2
workers. The pinned runs must write byte-identical files; the same settings with pinning turned
off (``DQ_NUMERICS=native``) must not, which shows the settings reach the libraries.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import dq_numerics
from tests.dq_policies.policy_data import tiny_checkpoints

ROOT = Path(__file__).resolve().parents[2]


def _flags() -> set[str]:
    for line in Path("/proc/cpuinfo").read_text().splitlines() if Path("/proc/cpuinfo").is_file() else []:
        if line.startswith("flags"):
            return set(line.partition(":")[2].split())
    return set()


AVX512 = {"avx512f", "avx512bw", "avx512vl", "avx512dq", "avx512cd"} <= _flags()
pytestmark = pytest.mark.skipif(not dq_numerics.pin().pinned, reason=f"kernels not pinned: {dq_numerics.pin().reason}")

# Another CPU's default choice (SkylakeX and avx512 only where this CPU runs them), one per run.
OTHER_BLAS = "SkylakeX" if AVX512 else "Prescott"
OTHER_TORCH = {"ATEN_CPU_CAPABILITY": "avx512" if AVX512 else "default", "MKL_CBWR": "COMPATIBLE",
               "ONEDNN_MAX_CPU_ISA": "AVX512_CORE" if AVX512 else "SSE41"}


def _clean_env(**env: str) -> dict[str, str]:
    clean = {k: v for k, v in os.environ.items() if k not in dq_numerics.PINNED and k != dq_numerics.OPT_OUT}
    return {**clean, **env}


def _run(tmp: Path, args: list[str], **env: str) -> subprocess.CompletedProcess[str]:
    res = subprocess.run(args, env=_clean_env(**env), cwd=tmp, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return res


def _dq(tmp: Path, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
    return _run(tmp, [sys.executable, "-m", "dq_cli.main", *args], **env)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def collections(tmp_path_factory) -> dict[str, Path]:
    """The same collection under other CPUs' kernels and worker counts, and once unpinned."""
    tmp = tmp_path_factory.mktemp("collections")
    runs = {"Haswell, 1 worker": ("1", {"OPENBLAS_CORETYPE": "Haswell"}),
            "Sandybridge, AVX numpy, 2 workers": ("2", {"OPENBLAS_CORETYPE": "Sandybridge",
                                                        "NPY_DISABLE_CPU_FEATURES": "AVX2 FMA3"}),
            f"{OTHER_BLAS}, 1 worker": ("1", {"OPENBLAS_CORETYPE": OTHER_BLAS}),
            NATIVE: ("1", {"OPENBLAS_CORETYPE": "Sandybridge", "DQ_NUMERICS": "native"})}
    files = {}
    for name, (workers, env) in runs.items():
        out = tmp / f"{len(files)}" / "ph.hdf5"
        out.parent.mkdir()
        _dq(tmp, "collect", "--preset", "square-ph", "--episodes-per-operator", "1", "--workers", workers,
            "--out", str(out), **env)
        files[name] = out
    return files


NATIVE = "Sandybridge, native"


def test_collection_is_the_same_bytes_under_other_kernels_and_worker_counts(collections):
    files = {name: _sha(path) for name, path in collections.items()}
    native = files.pop(NATIVE)
    assert len(set(files.values())) == 1, files
    assert native not in files.values(), "unpinned Sandybridge kernels gave the pinned bytes: the test shows nothing"


STUDY = """
[study]
name = "pooled"
seeds = [0, 1]

[datasets.ph]
path = "ph.hdf5"

[architectures.bc_rnn]
config = "tiny.toml"

[evaluation]
episodes = 4

[conditions.full]
dataset = "ph"
"""


def test_a_study_pools_with_a_run_on_another_cpus_recollection(collections):
    """A study published from one collection; the same study over the collection made under
    another CPU's kernels imports every cell; over the unpinned one, none (each named)."""
    from dq_study.importing import import_results
    from dq_study.study import prepare, write_results
    from dq_study.testing import FakeRunner

    def study(name: str) -> Path:
        folder = collections[name].parent
        (folder / "tiny.toml").write_text("[train]\nepochs = 1\n")
        (folder / "study.toml").write_text(STUDY)
        return folder / "study.toml"

    there = prepare(study("Haswell, 1 worker"), collections["Haswell, 1 worker"].parent / "run", FakeRunner())
    there.grid.run(FakeRunner())
    write_results(there)
    published = collections["Haswell, 1 worker"].parent / "run" / "results.json"
    cells = len(there.grid.tasks)
    assert cells == 2 and len({t.key for t in there.grid.tasks}) == cells
    for name in ("Sandybridge, AVX numpy, 2 workers", f"{OTHER_BLAS}, 1 worker"):
        here = prepare(study(name), collections[name].parent / "run", FakeRunner())
        summary = import_results(here.grid, published)
        assert len(summary.imported) == cells and summary.unmatched == 0, (name, summary.line())
    native = prepare(study(NATIVE), collections[NATIVE].parent / "run", FakeRunner())
    summary = import_results(native.grid, published)
    assert not summary.imported and summary.unmatched == summary.other_data == cells, summary.line()
    assert f"{cells} trained on other demos" in summary.line()


def test_rendered_frames_are_the_same_bytes_under_other_kernels_and_vector_widths(collections, tmp_path):
    """``dq render`` sets each stored state and renders it (Mesa's llvmpipe on the CPU, whose
    vector width follows the CPU unless ``LP_NATIVE_VECTOR_WIDTH`` says otherwise)."""
    source = collections["Haswell, 1 worker"]
    shas = set()
    for i, (workers, env) in enumerate((("1", {}), ("2", {"OPENBLAS_CORETYPE": OTHER_BLAS, "LP_NATIVE_VECTOR_WIDTH": "128",
                                                          "NPY_DISABLE_CPU_FEATURES": "AVX2 FMA3"}))):
        out = tmp_path / f"{i}.hdf5"
        _dq(tmp_path, "render", str(source), "--cameras", "agentview", "--size", "32", "--workers", workers,
            "--out", str(out), **env)
        shas.add(_sha(out))
    assert len(shas) == 1


ROBOSUITE_PATH = """
import hashlib, sys
import dq_envs, gymnasium as gym, numpy as np
from dq_policies import load_policy
env = gym.make("DQ/Square-v0", fast=False, max_episode_steps=120)
assert not env.unwrapped.fast
policy = load_policy("scripted:okay-4")
h = hashlib.sha256()
for seed in (0, 1):
    obs, _ = env.reset(seed=seed)
    policy.reset(seed=seed, env=env.unwrapped, n=1)
    for _ in range(120):
        obs, *_ = env.step(policy.act(obs))
        h.update(env.unwrapped.sim.get_state().flatten().tobytes())
print(h.hexdigest())
"""


def test_robosuites_own_step_is_the_same_under_other_kernels(tmp_path):
    """The path a user takes with ``fast=False`` (or an env the fast path does not cover): robosuite's
    controller and step in Python, with the operator's numpy."""
    out = {name: _run(tmp_path, [sys.executable, "-W", "ignore", "-c", ROBOSUITE_PATH], **env).stdout.strip()
           for name, env in (("Haswell", {"OPENBLAS_CORETYPE": "Haswell"}),
                             ("other", {"OPENBLAS_CORETYPE": "Sandybridge", "NPY_DISABLE_CPU_FEATURES": "AVX2 FMA3"}),
                             ("native", {"OPENBLAS_CORETYPE": "Sandybridge", "DQ_NUMERICS": "native"}))}
    assert out["Haswell"] == out["other"], out
    assert out["native"] != out["Haswell"], "unpinned kernels gave the pinned states: the test shows nothing"


def test_scripted_augmentation_is_the_same_bytes_under_other_kernels_and_worker_counts(tmp_path):
    shas = set()
    for workers, cpu in (("2", "Sandybridge"), ("1", OTHER_BLAS)):
        out = tmp_path / f"{cpu}.hdf5"
        _dq(tmp_path, "augment", "--policy", "scripted:expert", "--sigma", "0.05", "--episodes", "1", "--workers",
            workers, "--out", str(out), OPENBLAS_CORETYPE=cpu)
        shas.add(_sha(out))
    assert len(shas) == 1


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    return tiny_checkpoints(tmp_path_factory.mktemp("pinned_policies"))


# Both checkpoints evaluated in one process (the kernel choice is per process), recorded and summarised.
EVALUATE = """
import json, sys
from pathlib import Path
from dq_rollouts import EvalOptions, evaluate
out = {}
for i, spec in enumerate(sys.argv[2:]):
    rec = Path(f"{sys.argv[1]}_{i}.hdf5")
    # with action noise and recorded: the rollouts augmentation runs with a trained policy
    res = evaluate(spec, EvalOptions(episodes=2, horizon=16, env_id="DQ/Square-v0", record=rec, sigma=0.05))
    out[spec] = res.episodes
print(json.dumps(out, sort_keys=True))
"""


def test_evaluation_is_the_same_under_other_torch_and_blas_kernels(checkpoints, tmp_path):
    specs = [str(checkpoints[a]) for a in ("bc_rnn", "diffusion")]
    runs = {"pinned": {}, "other CPU": {**OTHER_TORCH, "OPENBLAS_CORETYPE": "Sandybridge"},
            "other CPU, native": {**OTHER_TORCH, "OPENBLAS_CORETYPE": "Sandybridge", "DQ_NUMERICS": "native"}}
    got = {}
    for name, env in runs.items():
        stem = str(tmp_path / name.replace(" ", "_").replace(",", ""))
        summary = _run(tmp_path, [sys.executable, "-c", EVALUATE, stem, *specs], **env).stdout.splitlines()[-1]
        got[name] = (summary, [_sha(Path(f"{stem}_{i}.hdf5")) for i in range(len(specs))])
    assert got["pinned"] == got["other CPU"], got
    assert not set(got["other CPU, native"][1]) & set(got["pinned"][1]), \
        "unpinned kernels gave the pinned bytes: the test shows nothing"


def test_a_process_that_loaded_numpy_first_is_told_and_left_alone():
    code = ("import warnings, os\nimport numpy\nwith warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n    import dq_numerics\n    p = dq_numerics.pin()\n"
            "print(p.pinned, [x.category.__name__ for x in w], os.environ.get('OPENBLAS_CORETYPE'))\n")
    clean = {k: v for k, v in os.environ.items() if k not in dq_numerics.PINNED}
    out = subprocess.run([sys.executable, "-c", code], env=clean, cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "['NumericsWarning']", "None"], out


def test_import_pins_and_the_loaded_libraries_report_the_pinned_choice():
    code = ("import json, dq_envs, scipy.linalg, torch, dq_numerics\nprint(json.dumps(dq_numerics.state()))\n")
    clean = {k: v for k, v in os.environ.items() if k not in dq_numerics.PINNED}
    state = json.loads(subprocess.run([sys.executable, "-c", code], env={**clean, "OPENBLAS_CORETYPE": "Sandybridge"},
                                      cwd=ROOT, capture_output=True, text=True, check=True).stdout)
    assert state["pin"].startswith("pinned (") and len(state["blas"]) == 2, state
    assert set(state["blas"].values()) == {"Haswell"}, state
    assert "AVX2" in state["numpy_dispatch"] and not any(f.startswith("AVX512") for f in state["numpy_dispatch"])
    assert state["torch_capability"] == "AVX2"
    native = json.loads(subprocess.run([sys.executable, "-c", code], env={**clean, "DQ_NUMERICS": "native"},
                                       cwd=ROOT, capture_output=True, text=True, check=True).stdout)
    assert native["pin"] == "not pinned: DQ_NUMERICS=native"
