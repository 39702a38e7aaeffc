"""Ray backend: episode jobs as Ray tasks on an existing cluster (or the one this process has
already started with ``ray.init``).

``RayBackend("auto")`` connects to the cluster Ray finds (``RAY_ADDRESS``, or one started on this
machine with ``ray start --head``); ``RayBackend("HOST:PORT")`` to that cluster's GCS address.
Before any work it checks that the cluster answers (a TCP probe of ``HOST:PORT``, then
``ray.init``) and that every policy spec loads on every alive node (a preflight task pinned to
each node); either failure raises :class:`RayBackendError` naming the address, node and spec.

The engine's groups of jobs travel ``groups_per_task`` at a time: one task of
:func:`dq_rollouts.worker.run_groups` (``num_cpus=1``) runs them one after the other, so a task
holds several episodes (fewer tasks for Ray to schedule and ship) and the results are those of one
task per group. A task whose worker process dies is
retried by Ray (``max_retries``), and since a group is a pure function of its jobs the retry
gives the same results. The driver consumes each job's result once, so a retried
episode is never duplicated, and nothing is written before a result has arrived whole.
"""

from __future__ import annotations

import socket
from collections.abc import Sequence
from typing import Any

from dq_errors import DQError, InvalidArgument
from dq_rollouts.jobs import Job, Result
from dq_rollouts.worker import check_policies, run_groups

__all__ = ["DEFAULT_GROUPS_PER_TASK", "DEFAULT_RETRIES", "RayBackend", "RayBackendError"]

DEFAULT_RETRIES = 3
DEFAULT_GROUPS_PER_TASK = 4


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
    """Run jobs as Ray tasks of ``groups_per_task`` groups; ``capacity`` (groups) keeps two tasks
    per cluster CPU in flight (tasks queue in Ray)."""

    def __init__(self, address: str = "auto", *, specs: list[str] | None = None,
                 max_retries: int = DEFAULT_RETRIES, groups_per_task: int = DEFAULT_GROUPS_PER_TASK) -> None:
        if isinstance(groups_per_task, bool) or not isinstance(groups_per_task, int) or groups_per_task < 1:
            raise InvalidArgument(f"groups_per_task must be a positive integer, got {groups_per_task!r}")
        ray = connect(address)
        self._ray = ray
        self.address = address
        self.groups_per_task = groups_per_task
        self._cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self.capacity = 2 * self._cpus * groups_per_task
        self._run = ray.remote(num_cpus=1, max_retries=int(max_retries), retry_exceptions=False)(run_groups)
        self._pending: list[list[Job]] = []
        self._running: dict[Any, list[list[Job]]] = {}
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
        self._pending.append(list(jobs))  # sent as tasks at the next wait()

    def _send(self) -> None:
        """Send the pending groups as tasks of at most ``groups_per_task``, and smaller when few
        are pending (a plan's last groups spread over the cluster's CPUs instead of one task)."""
        pending, self._pending = self._pending, []
        k = max(1, min(self.groups_per_task, -(-len(pending) // self._cpus)))
        for i in range(0, len(pending), k):
            groups = pending[i:i + k]
            self._running[self._run.remote(groups)] = groups

    def wait(self) -> list[Result]:
        self._send()
        if not self._running:
            return []
        done, _ = self._ray.wait(list(self._running), num_returns=1)
        more, _ = self._ray.wait(list(self._running), num_returns=len(self._running), timeout=0)
        out = []
        for ref in {*done, *more}:
            self._running.pop(ref)
            out.extend(self._ray.get(ref))
        return out

    def _cancel(self, force: bool) -> None:
        self._pending.clear()
        for ref in self._running:
            self._ray.cancel(ref, force=force)
        self._running.clear()

    def close(self) -> None:
        self._cancel(force=False)  # queued tasks; running ones finish and are dropped

    def abort(self) -> None:
        """Cancel every task, running ones included (their worker processes are killed)."""
        self._cancel(force=True)
