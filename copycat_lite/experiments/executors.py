"""Executors: where the runner's runs execute. The runner hands over jobs and gets results back.

The interface is one method, ``map(fn, jobs)``: call the picklable ``fn`` on every job
and yield each result as soon as it is ready (in any order). Stopping the iteration
with an exception (Ctrl-C, SIGTERM, a failed run) must stop the runs in flight so
that each saves its checkpoint. Records are the source of truth: a run whose record
exists is never handed to an executor, so any executor resumes a grid for free.

* :class:`LocalExecutor` - this machine: in this process for one worker, else a pool of
  ``spawn`` processes, one torch thread each.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
from typing import Any, Callable, Iterable, Iterator, Protocol, Sequence


class Executor(Protocol):
    def map(self, fn: Callable[[Any], Any], jobs: Sequence[Any]) -> Iterator[Any]:
        """``fn(job)`` for every job; each result as soon as it is ready."""


def interrupt_on_sigterm() -> None:
    """Turn SIGTERM (``kill``, a job scheduler's stop) into KeyboardInterrupt, so a run saves its checkpoint."""
    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)


def _in_worker(fn: Callable[[Any], Any], job: Any) -> Any:
    """A job in a worker process: stopped (SIGTERM, Ctrl-C), it leaves at once and takes no further job.

    ``train()`` has saved the run's checkpoint by the time the interrupt reaches here.
    """
    try:
        return fn(job)
    except KeyboardInterrupt:
        os._exit(130)


class LocalExecutor:
    """Runs on this machine: ``workers`` processes (one CPU core each), or this process for one worker."""

    def __init__(self, workers: int = 1):
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be a whole number of at least 1, got {workers!r}")
        self.workers = workers

    def map(self, fn: Callable[[Any], Any], jobs: Iterable[Any]) -> Iterator[Any]:
        jobs = list(jobs)
        if self.workers == 1 or len(jobs) <= 1:
            for job in jobs:  # here, a KeyboardInterrupt reaches the caller (a notebook keeps its kernel)
                yield fn(job)
            return
        context = multiprocessing.get_context("spawn")  # no forked torch or Jupyter state in workers
        with concurrent.futures.ProcessPoolExecutor(max_workers=self.workers, mp_context=context,
                                                    initializer=interrupt_on_sigterm) as pool:
            try:
                for future in concurrent.futures.as_completed([pool.submit(_in_worker, fn, job) for job in jobs]):
                    yield future.result()
            except BaseException:  # Ctrl-C, SIGTERM or a failed run: stop the workers, each saving its checkpoint
                processes = list((getattr(pool, "_processes", None) or {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for process in processes:
                    if process.is_alive():
                        process.terminate()  # SIGTERM: the worker's handler saves the run's checkpoint
                for process in processes:
                    process.join(timeout=60)
                raise
