"""Where a sweep's jobs run: a local process pool, or Ray.

Both run :func:`dags_slam.sweep.jobs.execute_job`, which starts the job's ``dags-slam`` child
process, and both give the same :class:`~dags_slam.sweep.jobs.Outcome` for the same job:

* :class:`PoolExecutor` (``--workers N``, and what runs when Ray is not installed): N threads
  of this process, each waiting on one child at a time;
* :class:`RayExecutor` (``--ray auto``: an embedded local Ray over this machine's cores;
  ``--ray ADDRESS``: an existing cluster): one Ray task per job asking for ``num_cpus`` = the
  cell's CPU share, with Ray's own retries off; a task whose worker died comes back as a
  failed outcome, and :func:`drive` retries it like any other failure.
"""

from __future__ import annotations

import os
import socket
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import Callable, Dict, Iterable, Optional, Tuple

from dags_slam.errors import DagsError
from dags_slam.sweep.jobs import Job, Outcome, execute_job


class PoolExecutor:
    """``workers`` jobs at a time, each in its own child process (module docstring)."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise DagsError(f"--workers: must be at least 1, got {workers}")
        self.workers = workers
        self.description = f"a local process pool of {workers} worker(s)"
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="dags-sweep")
        self._futures: Dict[Future, Job] = {}

    def submit(self, job: Job) -> None:
        self._futures[self._pool.submit(execute_job, job)] = job

    def pending(self) -> int:
        return len(self._futures)

    def next_done(self) -> Tuple[Job, Outcome]:
        done, _ = wait(list(self._futures), return_when=FIRST_COMPLETED)
        future = next(iter(done))
        job = self._futures.pop(future)
        try:
            return job, future.result()
        except Exception as exc:  # execute_job does not raise; a broken thread pool might
            return job, Outcome(job.key, False, job.attempt, f"the pool failed: {exc}")

    def close(self, cancel: bool = False) -> None:
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)
        self._futures.clear()


def ray_available() -> bool:
    """Whether ``import ray`` works here."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _probe_address(address: str) -> None:
    """Refuses a ``HOST:PORT`` where nothing listens (``ray.init`` would retry for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=10).close()
    except OSError as exc:
        raise DagsError(f"--ray {address}: no Ray cluster answers there ({exc.strerror or exc}); "
                        "start one with `ray start --head`, or use --ray auto for a local "
                        "Ray") from None


class RayExecutor:
    """Jobs as Ray tasks (module docstring). ``address`` ``"auto"`` starts an embedded local
    Ray with ``os.cpu_count()`` CPUs (not Ray's own meaning of ``auto``); anything else is the
    address of a running cluster (``HOST:PORT`` of its head, as ``ray start --head`` prints)."""

    def __init__(self, address: str, cpus_per_cell: int) -> None:
        try:
            import ray
        except ImportError:
            raise DagsError("--ray needs Ray: pip install 'dags-slam[sweep]' (or run the "
                            "cells in a local process pool with --workers N)") from None
        self._ray = ray
        self.cpus = cpus_per_cell
        try:
            if address == "auto":
                cores = os.cpu_count() or 1
                ray.init(address="local", num_cpus=cores, include_dashboard=False,
                         log_to_driver=False)
                self.description = f"an embedded local Ray ({cores} CPUs)"
            else:
                _probe_address(address)
                ray.init(address=address, log_to_driver=False)
                cpus = int(ray.cluster_resources().get("CPU", 0))
                self.description = f"the Ray cluster at {address} ({cpus} CPUs)"
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise DagsError(f"--ray {address}: cannot start or join Ray: {exc}") from exc
        largest = max((node.get("Resources", {}).get("CPU", 0) for node in ray.nodes()
                       if node.get("Alive")), default=0)
        if largest < cpus_per_cell:
            ray.shutdown()
            raise DagsError(f"--cpus-per-cell {cpus_per_cell}: no node of the Ray cluster has "
                            f"that many CPUs (the largest has {largest:g})")
        self._remote = ray.remote(max_retries=0)(execute_job)
        self._refs: Dict[object, Job] = {}

    def submit(self, job: Job) -> None:
        ref = self._remote.options(num_cpus=job.cpus, name=job.label).remote(job)
        self._refs[ref] = job

    def pending(self) -> int:
        return len(self._refs)

    def next_done(self) -> Tuple[Job, Outcome]:
        ray = self._ray
        ready, _ = ray.wait(list(self._refs), num_returns=1)
        job = self._refs.pop(ready[0])
        try:
            return job, ray.get(ready[0])
        except ray.exceptions.RayError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            return job, Outcome(job.key, False, job.attempt,
                                f"the Ray task failed ({type(exc).__name__}: {first})")

    def close(self, cancel: bool = False) -> None:
        if cancel:
            for ref in list(self._refs):
                try:
                    self._ray.cancel(ref, force=True)
                except Exception:  # already finished or its worker gone
                    pass
        self._refs.clear()
        self._ray.shutdown()


def drive(executor, jobs: Iterable[Job], retries: int,
          on_outcome: Callable[[Job, Outcome], None],
          on_retry: Optional[Callable[[Job, Outcome], None]] = None) -> None:
    """Runs every job on ``executor``; a failed attempt is run again (a new child process) up
    to ``retries`` more times, then ``on_outcome`` gets the last outcome, failed or not."""
    for job in jobs:
        executor.submit(job)
    while executor.pending():
        job, outcome = executor.next_done()
        if not outcome.ok and job.attempt <= retries:
            if on_retry is not None:
                on_retry(job, outcome)
            executor.submit(job.retry())
            continue
        on_outcome(job, outcome)
