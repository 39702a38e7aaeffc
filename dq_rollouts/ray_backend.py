"""Ray backend: episode jobs as Ray tasks on an existing cluster (or the one this process has
already started with ``ray.init``).

``RayBackend("auto")`` connects to the cluster Ray finds (``RAY_ADDRESS``, or one started on this
machine with ``ray start --head``); ``RayBackend("HOST:PORT")`` to that cluster's GCS address.
Before any work it checks that the cluster answers (a TCP probe of ``HOST:PORT``, then
``ray.init``) and that every policy spec loads on every alive node (a preflight task pinned to
each node); either failure raises :class:`RayBackendError` naming the address, node and spec.

Each group of jobs is one task of :func:`dq_rollouts.worker.run_group` (``num_cpus=1``); a task
whose worker process dies is retried by Ray (``max_retries``), and since a group is a pure
function of its jobs the retry gives the same results. The driver consumes each job's result once, so a retried
episode is never duplicated, and nothing is written before a result has arrived whole.
"""

from __future__ import annotations

import socket
from collections.abc import Sequence
from typing import Any

from dq_errors import DQError
from dq_rollouts.jobs import Job, Result
from dq_rollouts.worker import check_policies, run_group

__all__ = ["DEFAULT_RETRIES", "RayBackend", "RayBackendError"]

DEFAULT_RETRIES = 3


class RayBackendError(DQError):
    """The Ray cluster cannot be reached, or a policy cannot load on its workers."""


def _probe(address: str, timeout: float = 5.0) -> None:
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise RayBackendError(f"Ray address {address!r}: use 'auto' or HOST:PORT (the head's GCS port, e.g. 127.0.0.1:6379)")
    host = host.removeprefix("ray://") or "127.0.0.1"
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise RayBackendError(f"Ray cluster at {address} is unreachable ({exc}); start one with "
                              "`ray start --head --port=6379` or check the address") from exc


def connect(address: str) -> Any:
    """``ray`` connected to ``address`` (a no-op when this process is already connected)."""
    import ray

    if ray.is_initialized():
        return ray
    if address != "auto":
        _probe(address)
    import dq_numerics

    # A running cluster's workers did not inherit this process's settings: they receive them, so
    # they load numpy and torch with the kernels pinned as here.
    runtime_env = {"env_vars": dq_numerics.pinned_env()} if dq_numerics.pin().pinned else None
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False,
                 runtime_env=runtime_env)
    except Exception as exc:
        raise RayBackendError(f"cannot connect to the Ray cluster at {address!r}: {type(exc).__name__}: {exc}") from exc
    return ray


class RayBackend:
    """Run jobs as Ray tasks; ``capacity`` is twice the cluster's CPUs (tasks queue in Ray)."""

    def __init__(self, address: str = "auto", *, specs: list[str] | None = None,
                 max_retries: int = DEFAULT_RETRIES) -> None:
        ray = connect(address)
        self._ray = ray
        self.address = address
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.capacity = max(1, 2 * cpus)
        self._run = ray.remote(num_cpus=1, max_retries=int(max_retries), retry_exceptions=False)(run_group)
        self._running: dict[Any, list[Job]] = {}
        self.preflight(list(specs or []))

    def preflight(self, specs: list[str]) -> None:
        """Load every spec on every alive node; raise :class:`RayBackendError` on the first failure."""
        if not specs:
            return
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        ray = self._ray
        check = ray.remote(num_cpus=0, max_retries=0)(check_policies)
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        refs = {n["NodeManagerAddress"] + "/" + n["NodeID"][:8]: check.options(
            scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)).remote(specs) for n in nodes}
        for node, ref in refs.items():
            for spec, error in ray.get(ref).items():
                if error is not None:
                    raise RayBackendError(f"policy {spec!r} cannot load on Ray node {node}: {error} "
                                          "(checkpoint files must exist at the same path on every node)")

    def submit(self, jobs: Sequence[Job]) -> None:
        self._running[self._run.remote(list(jobs))] = list(jobs)

    def wait(self) -> list[Result]:
        if not self._running:
            return []
        done, _ = self._ray.wait(list(self._running), num_returns=1)
        more, _ = self._ray.wait(list(self._running), num_returns=len(self._running), timeout=0)
        out = []
        for ref in {*done, *more}:
            self._running.pop(ref)
            out.extend(self._ray.get(ref))
        return out

    def close(self) -> None:
        for ref in self._running:
            self._ray.cancel(ref)  # queued tasks; running ones finish and are dropped
        self._running.clear()

    def abort(self) -> None:
        """Cancel every task, running ones included (their worker processes are killed)."""
        for ref in self._running:
            self._ray.cancel(ref, force=True)
        self._running.clear()
