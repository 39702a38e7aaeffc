"""The Ray backend on a real local cluster (``ray.init(num_cpus=2)``, loopback only): the same
results as local processes, a killed worker costs only a retry, clear errors before any work."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from dq_datasets.hdf5 import RobomimicReader
from dq_rollouts import EvalOptions, evaluate
from dq_rollouts.ray_backend import RayBackend, RayBackendError, connect

ray = pytest.importorskip("ray")


def test_unreachable_cluster_is_refused_before_any_work():
    if ray.is_initialized():
        pytest.skip("this process is already connected to a cluster")
    with pytest.raises(RayBackendError, match="unreachable"):
        connect("127.0.0.1:1")
    with pytest.raises(RayBackendError, match="HOST:PORT"):
        connect("nonsense")


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, _node_ip_address="127.0.0.1")
    yield
    ray.shutdown()


def _ancestors(pid: int) -> set[int]:
    out = set()
    while pid > 1:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            break
        pid = int(fields[1])
        out.add(pid)
    return out


def _kill_a_rollout_worker() -> int | None:
    """SIGKILL one of this test's Ray worker processes that is running an episode."""
    me = os.getpid()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")[0].decode()
        except OSError:
            continue
        if cmd.startswith("ray::run_group") and me in _ancestors(int(entry.name)):
            os.kill(int(entry.name), signal.SIGKILL)
            return int(entry.name)
    return None


def test_policy_missing_on_workers_is_refused(cluster, tmp_path):
    with pytest.raises(RayBackendError, match="cannot load on Ray node"):
        RayBackend("auto", specs=[str(tmp_path / "gone.pt")])


def test_same_results_as_local_and_a_killed_worker_is_retried(cluster, tmp_path):
    opts = {"episodes": 4, "seed": 3, "horizon": 400, "sigma": 0.05}
    local = evaluate("scripted:expert", EvalOptions(workers=1, record=tmp_path / "local.hdf5", **opts))
    killed: list[int] = []
    stop = threading.Event()

    def kill_once() -> None:  # as soon as a task runs (a task carries several episodes)
        while not stop.is_set() and not killed:
            pid = _kill_a_rollout_worker()
            if pid is not None:
                killed.append(pid)
            time.sleep(0.05)

    killer = threading.Thread(target=kill_once, daemon=True)
    killer.start()
    try:
        on_ray = evaluate("scripted:expert", EvalOptions(ray="auto", record=tmp_path / "ray.hdf5", **opts))
    finally:
        stop.set()
        killer.join()
    assert killed, "no running Ray rollout worker found to kill"
    assert on_ray.episodes == local.episodes and on_ray.n == 4  # retried, not lost, not duplicated
    with RobomimicReader(tmp_path / "local.hdf5") as a, RobomimicReader(tmp_path / "ray.hdf5") as b:
        assert a.demos() == b.demos() == [f"demo_{i}" for i in range(4)]
        for d in a.demos():
            for f in ("actions", "executed_actions", "states", "obs/robot0_eef_pos"):
                assert a.array(d, f).tobytes() == b.array(d, f).tobytes(), (d, f)


def test_collect_on_ray_is_the_local_file(cluster, tmp_path):
    from dq_collect import collect, load_recipe

    recipe_path = tmp_path / "one.toml"
    recipe_path.write_text('name = "one"\nenv_id = "DQ/Square-v0"\nmax_episode_steps = 400\n'
                           'episodes_per_operator = 2\nvalid_fraction = 0.0\nsize_percents = []\n'
                           '[[operators]]\ntier = "better"\ncount = 1\n')
    recipe = load_recipe(recipe_path)
    collect(recipe, tmp_path / "local.hdf5", seed=1, workers=1)
    collect(recipe, tmp_path / "ray.hdf5", seed=1, ray="auto")
    with RobomimicReader(tmp_path / "local.hdf5") as a, RobomimicReader(tmp_path / "ray.hdf5") as b:
        assert a.demos() == b.demos() and len(a.demos()) == 2
        for d in a.demos():
            for f in a.fields(d):
                assert np.array_equal(a.array(d, f), b.array(d, f)), (d, f)
        assert {k: a.mask(k) for k in a.filter_keys()} == {k: b.mask(k) for k in b.filter_keys()}


def test_episodes_per_task_do_not_change_results(cluster):
    from dq_rollouts.backends import InProcessBackend
    from dq_rollouts.engine import Stream, run_streams
    from dq_rollouts.jobs import EnvSpec, EpisodeJob

    env = EnvSpec("DQ/Square-v0", 40)
    stream = Stream("s", lambda i: EpisodeJob(env, "scripted:better-3", 100 + i, 200 + i, sigma=0.05, record="all"), 7)

    def run(backend) -> list[tuple[int, int, bytes]]:
        out: list[tuple[int, int, bytes]] = []
        try:
            run_streams([stream], backend, lambda _, r: out.append((r.job.index, r.steps, r.record.actions.tobytes())))
        finally:
            backend.close()
        return out

    here = run(InProcessBackend())
    assert [i for i, _, _ in here] == list(range(7))
    for k in (1, 3, 4):
        backend = RayBackend("auto", groups_per_task=k)
        assert backend.capacity == 2 * 2 * k
        assert run(backend) == here, k
