"""Where episode jobs run. A backend is a small adapter with four members:

* ``capacity`` - how many groups of jobs the engine keeps in flight;
* ``submit(jobs)`` - start a group of jobs (returns at once);
* ``wait()`` - block until at least one group has finished and return the finished results
  (empty only when nothing is in flight);
* ``close()`` - release workers (the jobs still running finish first);
* ``abort()`` (optional; ``close`` stands in) - stop at once: running jobs are dropped unfinished.

:func:`running` closes a backend when the block ends and aborts it when the block raises (a
Ctrl-C included), so an interrupted command stops without waiting for running episodes, with every
result already delivered kept.

Every backend runs :func:`dq_rollouts.worker.run_group` on each group; grouping, ordering,
keeping and writing are the engine's (:mod:`dq_rollouts.engine`), so results do not depend on
the backend.
:class:`InProcessBackend` runs jobs here (and can drive in-memory policy objects);
:class:`ProcessBackend` runs them in ``workers`` spawned local processes;
:class:`dq_rollouts.ray_backend.RayBackend` runs them as Ray tasks on a cluster.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from typing import Protocol, Self, runtime_checkable

from dq_errors import InvalidArgument
from dq_policies.protocol import Policy
from dq_rollouts.jobs import EpisodeJob, Job, Result, check_positive
from dq_rollouts.worker import run_group

__all__ = ["Backend", "InProcessBackend", "ProcessBackend", "make_backend", "running"]


@runtime_checkable
class Backend(Protocol):
    capacity: int

    def submit(self, jobs: Sequence[Job]) -> None: ...

    def wait(self) -> list[Result]: ...

    def close(self) -> None: ...


class InProcessBackend:
    """Run groups one at a time in this process. ``policies`` maps specs to in-memory policy
    objects (a trainer's current model); other specs load with :func:`dq_policies.load_policy`."""

    capacity = 1

    def __init__(self, policies: Mapping[str, Policy] | None = None) -> None:
        self.policies = dict(policies or {})
        self._queue: deque[list[Job]] = deque()

    def submit(self, jobs: Sequence[Job]) -> None:
        self._queue.append(list(jobs))

    def wait(self) -> list[Result]:
        if not self._queue:
            return []
        jobs = self._queue.popleft()
        first = jobs[0]
        return run_group(jobs, self.policies.get(first.policy) if isinstance(first, EpisodeJob) else None)

    def close(self) -> None:
        self._queue.clear()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _worker_init() -> None:
    """Each worker is one of ``workers`` processes sharing the cores: one intra-op thread each;
    and it ignores SIGINT (a Ctrl-C reaches the whole process group: the driver alone handles it,
    and aborts the workers).

    torch's default (a thread per core) in every worker oversubscribes the machine; on 2 cores
    two OpenMP threads waiting on each other made a small model's step about 30x slower (measured
    while sizing the cpu training configs). Ray already sets OMP_NUM_THREADS per task.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


class ProcessBackend:
    """Run jobs in ``workers`` local processes (spawned: no MuJoCo or HDF5 state crosses over).

    Inside :func:`running`, a Ctrl-C only sets a flag that :meth:`wait` turns into
    ``KeyboardInterrupt`` between its polls: an interrupt raised at an arbitrary point of the
    driver could leave one of concurrent.futures' locks held (between a lock's acquire and its
    ``with`` block), and the shutdown that follows would wait on it forever. A second Ctrl-C
    raises at once.
    """

    poll_s = 0.2  # how often wait() looks at the interrupt flag

    def __init__(self, workers: int) -> None:
        check_positive("workers", workers)
        self.capacity = 2 * int(workers)
        self._pool = ProcessPoolExecutor(max_workers=int(workers), mp_context=get_context("spawn"),
                                         initializer=_worker_init)
        self._running: set[Future[list[Result]]] = set()
        self.interrupted = False

    def on_sigint(self, signum: int, frame: object) -> None:
        """The SIGINT handler :func:`running` installs while the backend runs."""
        if self.interrupted:
            raise KeyboardInterrupt
        self.interrupted = True

    def submit(self, jobs: Sequence[Job]) -> None:
        self._running.add(self._pool.submit(run_group, list(jobs)))

    def wait(self) -> list[Result]:
        if not self._running:
            return []
        while True:
            done, _ = wait(self._running, timeout=self.poll_s, return_when=FIRST_COMPLETED)
            if self.interrupted:
                raise KeyboardInterrupt
            if done:
                break
        self._running -= done
        return [res for f in done for res in f.result()]

    def _drop_running(self) -> None:
        for f in self._running:
            f.cancel()
        self._running.clear()

    def close(self) -> None:
        self._drop_running()
        self._pool.shutdown(wait=True, cancel_futures=True)

    def abort(self) -> None:
        """Terminate the workers (running episodes are lost; delivered results are not)."""
        self._drop_running()
        # concurrent.futures offers no public way to stop a running call before Python 3.14
        # (terminate_workers); its worker table is the only handle on the processes.
        procs = list((getattr(self._pool, "_processes", None) or {}).values())
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(timeout=2.0)
            if proc.is_alive():
                proc.kill()
        # Not waiting for the pool's manager thread: after an interrupt it may wait on a lock the
        # interrupted driver left held; the workers it manages are gone.
        self._pool.shutdown(wait=False, cancel_futures=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextmanager
def running(backend: Backend) -> Iterator[Backend]:
    """``backend`` for the block: closed at its end, aborted if it raises (Ctrl-C included).
    A backend with an ``on_sigint`` handler gets SIGINT while the block runs in the main thread
    (unless SIGINT is ignored, as for a shell's background job)."""
    handler = getattr(backend, "on_sigint", None)
    previous = signal.getsignal(signal.SIGINT)
    installed = (handler is not None and threading.current_thread() is threading.main_thread()
                 and previous is not signal.SIG_IGN)
    if installed:
        signal.signal(signal.SIGINT, handler)
    try:
        yield backend
    except BaseException:
        getattr(backend, "abort", backend.close)()
        raise
    else:
        backend.close()
    finally:
        if installed:
            signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)


def make_backend(workers: int = 1, ray: str | None = None, *, policies: Mapping[str, Policy] | None = None,
                 specs: list[str] | None = None) -> Backend:
    """``ray`` (``"auto"`` or an address) -> a Ray backend; ``workers == 1`` -> in process;
    else local processes. ``specs`` are checked on the Ray workers before any work."""
    if ray is not None:
        if policies:
            raise InvalidArgument("in-memory policies run in process only; save a checkpoint for Ray")
        from dq_rollouts.ray_backend import RayBackend

        return RayBackend(ray, specs=specs or [])
    if workers == 1 or policies:
        return InProcessBackend(policies)
    return ProcessBackend(workers)
