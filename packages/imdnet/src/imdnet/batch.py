"""One function over many independent jobs, in local processes or on a ``dask.distributed`` cluster.

The engine of ``imd dataset build``, ``imd denoise IN... -o DIR`` and ``imd bench``: every job is one task that
can be run again (it writes its result atomically, or nothing), results come back as they finish, and a job whose
worker process died is reported, not fatal. ``executor="dask"`` needs the ``cluster`` extra
(``pip install 'imdnet[cluster]'``); nothing here imports dask until it is asked for.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args

from icosphere.errors import one_line
from imdnet.errors import ImdnetError

__all__ = ["EXECUTORS", "Executor", "Outcome", "check_executor", "run_jobs", "WORKER_LOST"]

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


def _distributed():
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
        _distributed()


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
        ``"local"``: in this process (``workers`` None or 1, or a single job) or in ``workers`` processes of this
        machine, each sent one job at a time. A process that dies (killed, out of memory) loses the job it was
        sent and only that one: it is reported lost, a new process takes its place and runs the jobs still to
        start.
        ``"dask"``: tasks on the ``dask.distributed`` cluster of ``scheduler`` (``"tcp://host:8786"``), or, without
        one, on a ``LocalCluster`` of ``workers`` processes (default: one per CPU core) with one thread each. Every
        worker must see the files the jobs name (shared storage for a cluster of several machines). A task whose
        workers died is retried by dask (``distributed.scheduler.allowed-failures``), then reported lost.
    workers : int, optional
        Processes of this machine (not with ``scheduler``).
    scheduler : str, optional
        Address of a running ``dask.distributed`` scheduler.
    initializer : callable, optional
        Run by each local worker process when it starts (e.g. signal handlers); a module-level function.
    start_method : str, optional
        ``multiprocessing`` start method of the local processes (default: the platform's).

    Yields
    ------
    outcome : Outcome
        ``lost`` is set for a job whose worker process died (killed, out of memory): the others go on.

    Raises
    ------
    Exception
        Whatever ``fn`` (or ``initializer``) raised, with the worker's traceback as its cause: no further job
        starts, the local processes are ended (only this call's own), then it propagates. The same for
        KeyboardInterrupt (Ctrl-C) and for the caller closing the generator.
    ImdnetError
        A scheduler that cannot be reached, or a connection to the cluster lost while jobs were running (the
        message names the scheduler; running the command again runs what did not finish).

    Notes
    -----
    Stopping a dask run (Ctrl-C, or an error) cancels the tasks that have not started. Tasks already running on
    the cluster of a ``scheduler`` are not interrupted: they finish and write their outputs (atomically, so a
    rerun finds each either complete or missing). A ``LocalCluster`` started here ends with the run, its running
    tasks with it.

    Examples
    --------
    >>> sorted((o.index, o.result) for o in run_jobs(abs, [-3, 2, -1], workers=2))
    [(0, 3), (1, 2), (2, 1)]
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
    """``workers`` processes, each sent one job at a time through its own pipe, so that a process that dies is known
    to have been running exactly the job it was sent (a ``ProcessPoolExecutor`` whose worker dies fails every job
    it holds, and ends its other workers mid-job)."""
    import multiprocessing
    from multiprocessing.connection import wait

    context = multiprocessing.get_context(start_method)
    queue = iter(enumerate(jobs))
    processes: dict = {}  # connection -> its process: this call's processes, until they are joined
    running: dict = {}  # connection -> index of the job its process was sent

    def start(conn=None) -> None:
        """Send the next job to the process of ``conn`` (a new process if None), if a job is left."""
        nxt = next(queue, None)
        if nxt is None:
            return
        if conn is None:
            conn, child = context.Pipe()
            process = context.Process(target=_worker, args=(child, fn, initializer), name="imdnet-batch-worker")
            process.start()
            child.close()
            processes[conn] = process
        running[conn] = nxt[0]
        with contextlib.suppress(BrokenPipeError, ConnectionResetError):  # it died already: seen by wait()
            conn.send(nxt[1])

    def end(conn) -> None:
        processes.pop(conn).join()
        conn.close()

    try:
        for _ in range(min(workers, len(jobs))):
            start()
        while running:
            sentinels = {processes[conn].sentinel: conn for conn in running}
            for ready in wait([*running, *sentinels]):  # an answer, or a process that ended
                conn = sentinels.get(ready, ready)
                if conn not in running:  # its pipe and its sentinel were both ready
                    continue
                try:
                    message = conn.recv() if conn.poll() else None
                except (EOFError, OSError):
                    message = None
                i = running.pop(conn)
                if message is None:  # it died running job i
                    end(conn)
                    yield Outcome(i, lost=WORKER_LOST)
                    start()  # a new process in its place
                elif message[0] == "error":
                    _, error, trace = message
                    error.__cause__ = _RemoteTraceback(trace)
                    raise error
                else:
                    yield Outcome(i, message[1])
                    start(conn)
        for conn in processes:
            with contextlib.suppress(BrokenPipeError, ConnectionResetError):
                conn.send(None)  # no job left: it returns
        for conn in list(processes):
            end(conn)
    except BaseException:  # fn raised, Ctrl-C, a signal, or the caller stopped: nothing further starts
        for process in processes.values():
            process.terminate()  # with the initializer's handlers: ends at once, leaving no temporary file
        for conn, process in processes.items():
            process.join(10)
            if process.exitcode is None:  # it handles SIGTERM and goes on
                process.kill()
                process.join()
            conn.close()
        raise


class _RemoteTraceback(Exception):
    """The traceback of an exception raised in a worker process (the cause of the one raised here)."""

    def __str__(self) -> str:
        return self.args[0]


def _worker(conn, fn, initializer) -> None:
    """A local worker process: ``fn(job)`` for every job received until None, each answered with ``("result",
    value)`` or ``("error", exception, traceback)``."""
    try:
        try:
            if initializer is not None:
                initializer()
        except Exception as e:  # noqa: BLE001 - handed to the parent, which raises it
            conn.send(("error", *_portable(e)))
            return
        while (job := conn.recv()) is not None:
            try:
                message = ("result", fn(job))
            except Exception as e:  # noqa: BLE001 - handed to the parent, which raises it
                message = ("error", *_portable(e))
            try:
                conn.send(message)
            except Exception as e:  # noqa: BLE001 - a result (or an exception) that cannot be pickled
                conn.send(("error", *_portable(e)))
    except (EOFError, BrokenPipeError):  # the parent is gone
        return
    except KeyboardInterrupt:  # Ctrl-C reached the whole process group: the parent ends the processes
        raise SystemExit(130) from None


def _portable(e: Exception) -> tuple[Exception, str]:
    """``e`` and its formatted traceback, ``e`` replaced by a RuntimeError naming it if it cannot be pickled."""
    import pickle

    trace = "".join(traceback.format_exception(type(e), e, e.__traceback__))
    try:
        pickle.loads(pickle.dumps(e))
    except Exception:  # noqa: BLE001 - whatever pickling an arbitrary exception raises
        e = RuntimeError(f"{type(e).__name__}: {e}")
    return e, trace


def _dask(fn, jobs, workers, scheduler) -> Iterator[Outcome]:
    import logging

    distributed = _distributed()
    where = f"scheduler {scheduler}" if scheduler is not None else "the local dask cluster"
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
                raise ImdnetError(f"scheduler {scheduler}: cannot connect ({one_line(e)})") from None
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
                except (distributed.CancelledError, OSError, TimeoutError) as e:
                    if fut.status == "error":  # what fn raised (an OSError, say): as it is
                        raise
                    # cancelled (the client lost the scheduler), or the connection closed (CommClosedError)
                    reason = getattr(e, "reason", None) or one_line(e)
                    raise ImdnetError(f"{where}: connection lost or jobs cancelled while they ran ({reason}); run "
                                      "the command again to run those that did not finish") from None
                yield Outcome(i, result)
        finally:  # the tasks not started must not go on without us (the running ones of a scheduler finish)
            with contextlib.suppress(Exception):  # a connection already lost: nothing to cancel
                client.cancel([f for f, _ in live.values()])
