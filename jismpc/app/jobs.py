"""Walks run in parallel, for the push campaign, the experiments and the sweep: a local process pool (or a Dask
cluster) whose workers are stopped cleanly on an interrupt, results handed back as they finish, a progress line."""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

from jismpc import bounds
from jismpc.errors import ConfigError, JisMpcError

EXECUTORS = ("process", "dask")


def _check_executor(executor: str, workers: int | None, scheduler: str | None) -> None:
    if executor not in EXECUTORS:
        raise ConfigError(f"executor: unknown {executor!r}; valid: {list(EXECUTORS)}")
    if workers is not None:
        bounds.WORKERS.check("workers", workers)
    if scheduler is not None and executor != "dask":
        raise ConfigError(f"scheduler: a scheduler address needs executor='dask', got executor={executor!r}")


def default_workers() -> int:
    """The cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _worker_init() -> None:
    """A worker leaves SIGINT to the main process (a terminal's Ctrl-C reaches the whole group), which stops
    the workers itself (:func:`_terminate`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Terminate a process pool's workers (the executor offers no public way to stop a running job)."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=2.0)
        if process.is_alive():
            process.kill()


@contextmanager
def job_pool(
    executor: str = "process", workers: int | None = None, scheduler: str | None = None
) -> Iterator[tuple[Callable, Callable]]:
    """(submit(fn, arg) -> future, wait_first(futures) -> done set) on processes or Dask."""
    _check_executor(executor, workers, scheduler)
    if executor == "process":
        pool = ProcessPoolExecutor(
            max_workers=workers or default_workers(),
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
        )
        try:
            yield pool.submit, lambda fs: wait_futures(fs, return_when=FIRST_COMPLETED).done
        except BaseException:  # an interrupt (or an error): stop the running walks now, not when they end
            _terminate(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import wait as wait_dask
    except ImportError:
        raise ConfigError("executor: 'dask' needs dask.distributed (pip install 'dask[distributed]')") from None
    cluster = (
        None
        if scheduler
        else LocalCluster(
            n_workers=workers or default_workers(), threads_per_worker=1, processes=True, dashboard_address=None
        )
    )
    client = Client(scheduler or cluster)
    try:
        yield (
            lambda fn, arg: client.submit(fn, arg, pure=False),
            lambda fs: wait_dask(list(fs), return_when="FIRST_COMPLETED").done,
        )
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_jobs(
    fn: Callable[[Any], Any],
    jobs: Iterable,
    on_result: Callable[[Any, Any], Iterable],
    executor: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
) -> None:
    """Run ``fn`` on every job; ``on_result(job, result)`` returns follow-up jobs to run too."""
    with job_pool(executor, workers, scheduler) as (submit, wait_first):
        pending = {submit(fn, job): job for job in jobs}
        while pending:
            for future in wait_first(set(pending)):
                job = pending.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool:  # a worker killed from outside (a signal to the process group, OOM)
                    raise JisMpcError(
                        "a worker process died (killed from outside?); the runs so far are lost"
                    ) from None
                for new in on_result(job, result):
                    pending[submit(fn, new)] = new


class Progress:
    """One stderr line per finished run: done/total, elapsed time and ETA (silent if quiet).

    With exact=False the total is an upper bound (a bisection may end early) and so is the ETA."""

    def __init__(self, label: str, total: int, quiet: bool, exact: bool = True):
        self.label, self.total, self.quiet, self.exact = label, total, quiet, exact
        self.done, self._t0 = 0, time.perf_counter()

    def tick(self, message: str) -> None:
        self.done += 1
        if self.quiet:
            return
        elapsed = time.perf_counter() - self._t0
        remaining = max(self.total - self.done, 0)
        eta = elapsed / self.done * remaining
        sys.stderr.write(
            f"{self.label} {self.done}/{'' if self.exact else '<='}{self.total} runs, {_clock(elapsed)} elapsed, "
            f"ETA {_clock(eta)}: {message}\n"
        )
        sys.stderr.flush()


def _clock(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m // 60}:{m % 60:02d}:{s:02d}" if m >= 60 else f"{m}:{s:02d}"


# --- the campaign ----------------------------------------------------------------------
