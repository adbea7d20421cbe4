"""Where tasks run: in this process, in a local process pool, or on a Dask cluster (local or remote).

Every engine is one :class:`Engine` over a :class:`concurrent.futures.Executor` and has
``map(fn, tasks, on_done) -> results`` (results in task order; ``on_done(task, result)``
is called in this process as each task finishes, so the cache is written while the batch runs),
``submit(fn, task) -> future`` with ``wait_first(futures) -> done futures`` (for
:class:`plant_sim.reproduce.queue.TaskQueue`, which decides what runs next) and is a context manager that
releases its workers. The task function and the tasks are plain picklable values,
so a remote cluster (``--dask-scheduler tcp://HOST:PORT``) runs exactly what the local engines run; its
workers need this package installed (``pip install -e .``) and the same data.

========== ============================================================================================
serial     :class:`InlineExecutor`: one task after the other in this process (tests, debugging)
pool       :class:`concurrent.futures.ProcessPoolExecutor` with ``spawn`` workers
dask       Dask's executor on a :class:`distributed.LocalCluster` (processes, one thread each) or a
           running scheduler
========== ============================================================================================
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, as_completed, wait
from typing import Any

ENGINES = ("dask", "pool", "serial")


def default_workers() -> int:
    """Cores this process may use [-]."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class InlineExecutor(Executor):
    """A :class:`concurrent.futures.Executor` that runs each call at once, in this process."""

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        """Run ``fn(*args, **kwargs)`` now; a finished future (holding its result or its exception)."""
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - handed to the caller through the future
            f.set_exception(exc)
        return f


class Engine:
    """Tasks on a :class:`concurrent.futures.Executor`: ``map``, ``submit``, ``wait_first``, ``close``.

    Parameters
    ----------
    executor : any executor whose futures are :class:`concurrent.futures.Future` (the inline one, a
        process pool, Dask's ``Client.get_executor()``).
    n_workers : tasks it runs at once [-] (the queue keeps that many running).
    name : shown in results.json (``serial``, ``pool``, ``dask``).
    """

    name = "engine"

    def __init__(self, executor: Executor, n_workers: int, name: str | None = None):
        self.executor, self.n_workers = executor, n_workers
        if name is not None:
            self.name = name

    def map(self, fn: Callable, tasks: Sequence, on_done: Callable | None = None) -> list:
        """``fn(task)`` of every task, in task order; ``on_done(task, result)`` as each one finishes."""
        out: list = [None] * len(tasks)

        def finish(f: Future, i: int) -> None:
            out[i] = f.result()
            if on_done is not None:
                on_done(tasks[i], out[i])

        pending: dict[Future, int] = {}
        for i, t in enumerate(tasks):
            f = self.submit(fn, t)
            if f.done():  # the inline executor: handled before the next task runs
                finish(f, i)
            else:
                pending[f] = i
        for f in as_completed(pending):
            finish(f, pending[f])
        return out

    def submit(self, fn: Callable, task: object) -> Future:
        """Start ``fn(task)``; its future."""
        return self.executor.submit(fn, task)

    def wait_first(self, futures: Sequence) -> list:
        """The futures of ``futures`` that are done (blocks until at least one is)."""
        return list(wait(futures, return_when=FIRST_COMPLETED).done)

    def close(self) -> None:
        """Release the workers (the inline executor has nothing running)."""
        self.executor.shutdown(wait=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialEngine(Engine):
    """Run tasks one after the other in this process (:class:`InlineExecutor`)."""

    name = "serial"

    def __init__(self) -> None:
        super().__init__(InlineExecutor(), 1)


class PoolEngine(Engine):
    """A :class:`concurrent.futures.ProcessPoolExecutor` of ``n_workers`` spawned processes."""

    name = "pool"

    def __init__(self, n_workers: int | None = None):
        n = n_workers or default_workers()
        super().__init__(ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")), n)

    def close(self) -> None:
        """Cancel the queued tasks, wait for the running ones, release the processes."""
        self.executor.shutdown(wait=True, cancel_futures=True)


class DaskEngine(Engine):
    """Dask's executor (``Client.get_executor(pure=False)``) on a new :class:`distributed.LocalCluster` or
    on ``scheduler_address``.

    Parameters
    ----------
    scheduler_address : ``tcp://HOST:PORT`` of a running scheduler; ``None`` starts a LocalCluster.
    n_workers : workers of the LocalCluster (processes, one thread each) [-]; default the cores.
    """

    name = "dask"

    def __init__(self, scheduler_address: str | None = None, n_workers: int | None = None):
        from distributed import Client, LocalCluster

        self.cluster = None
        if scheduler_address is None:
            n = n_workers or default_workers()
            self.cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # any free port: never clash with another cluster
                memory_limit=0,
            )
            self.client = Client(self.cluster)
        else:
            self.client = Client(scheduler_address)
            n = max(1, len(self.client.scheduler_info().get("workers", {})))
        self.address = self.client.scheduler.address
        super().__init__(self.client.get_executor(pure=False), n)

    def close(self) -> None:
        """Cancel what has not finished (a failed or interrupted run stops at once), release the cluster."""
        try:
            self.executor.shutdown(wait=False)
        finally:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()


def make_engine(name: str = "dask", n_workers: int | None = None, scheduler_address: str | None = None):
    """The engine ``name`` (``dask``, ``pool`` or ``serial``); a scheduler address implies ``dask``."""
    if scheduler_address is not None:
        return DaskEngine(scheduler_address)
    if name == "dask":
        return DaskEngine(None, n_workers)
    if name == "pool":
        return PoolEngine(n_workers)
    if name == "serial":
        return SerialEngine()
    raise ValueError(f"engine must be one of {ENGINES}, got {name!r}")
