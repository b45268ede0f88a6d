"""Executors: where the runner's runs execute. The runner hands over jobs and gets results back.

The interface is one method, ``map(fn, jobs)``: call the picklable ``fn`` on every job
and yield each result as soon as it is ready (in any order). Stopping the iteration
with an exception (Ctrl-C, SIGTERM, a failed run) must stop the runs in flight so
that each saves its checkpoint. Records are the source of truth: a run whose record
exists is never handed to an executor, so any executor resumes a grid for free.

* :class:`LocalExecutor` - this machine: in this process for one worker, else a pool of
  ``spawn`` processes, one torch thread each.
* :class:`RayExecutor` - a Ray cluster (``ray start`` on a head and its workers), or a local
  Ray instance: each run is one Ray task asking for one CPU, or one GPU where runs train on
  CUDA. Every node needs this project installed (``pip install -r environment.txt``); a
  run's checkpoint and trained weights stay in the cache of the node that ran it, and its
  record comes back to the machine the sweep runs on.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
from typing import Any, Callable, Iterable, Iterator, Protocol, Sequence

# what a Ray worker must see as the sweep does (a local instance's workers get them; a cluster's nodes set their own)
FORWARDED_ENV = ("COPYCAT_CACHE", "COPYCAT_PRESET", "MUJOCO_GL")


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


def _ray_task(fn: Callable[[Any], Any], job: Any) -> Any:
    """A job as a Ray task: ``ray.cancel`` raises KeyboardInterrupt in it, and ``train()`` saves the checkpoint."""
    return fn(job)


RAY_START_TRIES = 3


def _init_ray(**kwargs) -> None:
    """``ray.init``, tried again when a local instance's node does not come up in time.

    Ray 2.60 waits a fixed 30 s for a new node's raylet to register and then gives up ("The
    current node timed out during startup"); on a 2-core machine whose cores are busy (measured:
    two training runs beside it) that wait is exceeded, while a second try usually succeeds.
    """
    import ray

    for attempt in range(1, RAY_START_TRIES + 1):
        try:
            ray.init(**kwargs)
            return
        except Exception as err:  # Ray raises a bare Exception for this
            if "timed out during startup" not in str(err) or attempt == RAY_START_TRIES:
                raise
            ray.shutdown()


class RayExecutor:
    """Runs each job as a Ray task: one CPU each, or one GPU each when ``gpus_per_run`` is 1.

    ``address``: ``None`` starts a local Ray instance (``num_cpus`` CPUs, default all of this
    machine's); ``"auto"`` or ``"HOST:PORT"`` joins a running cluster. ``gpus_per_run="auto"``
    asks for a GPU per run when the cluster has any (and runs then train on CUDA with the
    presets' ``device="auto"``). Ctrl-C or SIGTERM cancels the runs in flight (each saves its
    checkpoint) and the queued ones, and leaves a Ray instance it started shut down.
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None, gpus_per_run: float | str = "auto"):
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ImportError("the Ray executor needs ray: pip install -r environment.txt (it pins ray)") from None
        self.address, self.num_cpus, self.gpus_per_run = address, num_cpus, gpus_per_run

    def map(self, fn: Callable[[Any], Any], jobs: Iterable[Any]) -> Iterator[Any]:
        import ray

        jobs = list(jobs)
        if not jobs:
            return
        started_here = not ray.is_initialized()
        if started_here:
            env = {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
            options = {"runtime_env": {"env_vars": env}} if self.address is None and env else {}
            # "local": a new instance here, never a cluster that RAY_ADDRESS or `ray start` left around
            _init_ray(address=self.address or "local", num_cpus=self.num_cpus if self.address is None else None,
                      include_dashboard=False, log_to_driver=False, **options)
        try:
            gpus = self.gpus_per_run
            if gpus == "auto":
                gpus = 1 if ray.cluster_resources().get("GPU", 0) >= 1 else 0
            task = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=0)(_ray_task)
            pending = [task.remote(fn, job) for job in jobs]
            try:
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    yield ray.get(done[0])
            except BaseException:  # Ctrl-C, SIGTERM or a failed run: cancel what is left
                for ref in pending:
                    ray.cancel(ref)  # a running task gets KeyboardInterrupt: train() saves its checkpoint
                if pending:  # let them save before the instance goes
                    ray.wait(pending, num_returns=len(pending), timeout=60)
                raise
        finally:
            if started_here:
                ray.shutdown()
