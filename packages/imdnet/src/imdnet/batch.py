"""One function over many independent jobs, in local processes or on a ``dask.distributed`` cluster.

The engine of ``imd dataset build`` and ``imd denoise IN... -o DIR``: every job is one task that can be run
again (it writes its result atomically, or nothing), results come back as they finish, and a job whose worker
process died is reported, not fatal. ``executor="dask"`` needs the ``cluster`` extra
(``pip install 'imdnet[cluster]'``); nothing here imports dask until it is asked for.
"""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args

from imdnet.errors import ImdnetError

__all__ = ["EXECUTORS", "Executor", "Outcome", "check_executor", "distributed_module", "run_jobs", "WORKER_LOST"]

#: Where the jobs run: ``"local"`` processes of this machine, or a ``"dask"`` (``dask.distributed``) cluster.
Executor = Literal["local", "dask"]
EXECUTORS: tuple[str, ...] = get_args(Executor)
#: How to install what ``executor="dask"`` needs.
CLUSTER_HINT = "pip install 'imdnet[cluster]'"
#: Tasks submitted to a cluster at a time (more as they finish).
_IN_FLIGHT = 4096
#: The reason of a job whose worker process died while running it.
WORKER_LOST = "its worker process died while running it (killed, or out of memory); run again to retry it"


@dataclass(frozen=True)
class Outcome:
    """A finished job: ``index`` (its position in ``jobs``) and ``result`` (what the function returned), or
    ``lost`` (a one-line reason, ``result`` None) when the worker process running it died."""

    index: int
    result: Any = None
    lost: str | None = None


def distributed_module():
    """``dask.distributed``, imported now.

    Raises
    ------
    ImdnetError
        If it is not installed (the message says how to install it).
    """
    try:
        from dask import distributed
    except ImportError:
        raise ImdnetError(f"executor 'dask' needs dask.distributed, which is not installed: {CLUSTER_HINT}") from None
    return distributed


def check_executor(executor: str, workers: int | None = None, scheduler: str | None = None) -> None:
    """Refuse a combination :func:`run_jobs` cannot run, before any work.

    Raises
    ------
    ImdnetError
        An unknown executor, ``workers`` < 1, ``scheduler`` without ``executor="dask"`` or together with
        ``workers`` (a running cluster has its own workers), or ``"dask"`` without dask installed.

    Examples
    --------
    >>> check_executor("local", workers=2)
    >>> check_executor("local", scheduler="tcp://10.0.0.1:8786")
    Traceback (most recent call last):
    ...
    imdnet.errors.ImdnetError: scheduler applies to executor 'dask' only, got executor 'local'
    """
    if executor not in EXECUTORS:
        raise ImdnetError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ImdnetError(f"workers must be an integer >= 1, got {workers!r}")
    if scheduler is not None:
        if executor != "dask":
            raise ImdnetError(f"scheduler applies to executor 'dask' only, got executor {executor!r}")
        if workers is not None:
            raise ImdnetError("workers sizes a local cluster; the cluster of a scheduler has its own workers")
    if executor == "dask":
        distributed_module()


def run_jobs(fn: Callable[[Any], Any], jobs: Sequence, *, executor: str = "local", workers: int | None = None,
             scheduler: str | None = None, initializer: Callable[[], None] | None = None,
             start_method: str | None = None) -> Iterator[Outcome]:
    """Run ``fn(job)`` for every job; yield an :class:`Outcome` as each finishes (in the order they finish).

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled by name), ``fn(job) -> result``.
    jobs : sequence
        Its arguments, picklable.
    executor : {"local", "dask"}
        ``"local"``: in this process (``workers`` None or 1, or a single job) or a pool of ``workers`` processes.
        ``"dask"``: tasks on the ``dask.distributed`` cluster of ``scheduler`` (``"tcp://host:8786"``), or, without
        one, on a ``LocalCluster`` of ``workers`` processes (default: one per CPU core) with one thread each. Every
        worker must see the files the jobs name (shared storage for a cluster of several machines).
    workers : int, optional
        Processes of this machine (not with ``scheduler``).
    scheduler : str, optional
        Address of a running ``dask.distributed`` scheduler.
    initializer : callable, optional
        Run by each local pool process when it starts (e.g. signal handlers).
    start_method : str, optional
        ``multiprocessing`` start method of the local pool (default: the platform's).

    Yields
    ------
    outcome : Outcome
        ``lost`` is set for a job whose worker process died (killed, out of memory): the others go on.

    Raises
    ------
    Exception
        Whatever ``fn`` raised: the jobs not finished are cancelled, then it propagates. A scheduler that cannot
        be reached is an ``ImdnetError``.
    """
    check_executor(executor, workers, scheduler)
    jobs = list(jobs)
    if not jobs:
        return
    if executor == "dask":
        yield from _dask(fn, jobs, workers, scheduler)
    elif (workers or 1) == 1 or len(jobs) == 1:
        for i, job in enumerate(jobs):
            yield Outcome(i, fn(job))
    else:
        yield from _pool(fn, jobs, workers, initializer, start_method)


def _pool(fn, jobs, workers, initializer, start_method) -> Iterator[Outcome]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context(start_method) if start_method else None
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=context, initializer=initializer) as pool:
        futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
        try:
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except BrokenProcessPool:  # a worker died: this job and those queued behind it have no result
                    yield Outcome(futures[fut], lost=WORKER_LOST)
                    continue
                yield Outcome(futures[fut], result)
        except BaseException:  # fn raised, Ctrl-C, a signal, or the caller stopped: nothing further starts
            pool.shutdown(wait=False, cancel_futures=True)
            for child in multiprocessing.active_children():
                child.terminate()  # with the initializer's handlers: ends at once, leaving no temporary file
            raise


def _dask(fn, jobs, workers, scheduler) -> Iterator[Outcome]:
    import logging

    distributed = distributed_module()
    with contextlib.ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.CRITICAL))  # the outcomes say what failed
            client = stack.enter_context(distributed.Client(cluster))
        else:
            try:
                client = stack.enter_context(distributed.Client(scheduler))
            except (OSError, ValueError) as e:  # unreachable, timed out, or not an address
                raise ImdnetError(f"scheduler {scheduler}: cannot connect ({' '.join(str(e).split())})") from None
        live: dict = {}  # future key -> (future, job index): the tasks submitted and not yet reported
        queue = iter(enumerate(jobs))

        def submit(n: int) -> list:
            futures = []
            for i, job in itertools.islice(queue, n):
                fut = client.submit(fn, job, pure=False)  # pure=False: run again on a rerun, never a cached result
                live[fut.key] = fut, i
                futures.append(fut)
            return futures

        try:
            finished = distributed.as_completed(submit(_IN_FLIGHT))
            for fut in finished:
                for more in submit(1):  # a bounded number in flight: a million jobs need no million futures
                    finished.add(more)
                _, i = live.pop(fut.key)
                try:
                    result = fut.result()
                except distributed.KilledWorker:  # its workers died running it (the scheduler's allowed-failures)
                    yield Outcome(i, lost=WORKER_LOST)
                    continue
                yield Outcome(i, result)
        finally:  # on the cluster of a scheduler, the tasks not finished must not go on without us
            client.cancel([f for f, _ in live.values()])
