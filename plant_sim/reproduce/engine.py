"""Where tasks run: in this process, in a local process pool, or on a Dask cluster (local or remote).

Every engine has ``map(fn, tasks, on_done) -> results`` (results in task order; ``on_done(task, result)``
is called in this process as each task finishes, so the cache is written while the batch runs),
``submit(fn, task) -> future`` with ``wait_first(futures) -> done futures`` (for
:class:`plant_sim.reproduce.queue.TaskQueue`, which decides what runs next) and is a context manager that
releases its workers. The task function and the tasks are plain picklable values,
so a remote cluster (``--dask-scheduler tcp://HOST:PORT``) runs exactly what the local engines run; its
workers need this package installed (``pip install -e .``) and the same data.

========== ============================================================================================
serial     one task after the other in this process (tests, debugging)
pool       :class:`concurrent.futures.ProcessPoolExecutor` with ``spawn`` workers
dask       :class:`distributed.LocalCluster` (processes, one thread each) or a running scheduler
========== ============================================================================================
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, as_completed, wait

ENGINES = ("dask", "pool", "serial")


def default_workers() -> int:
    """Cores this process may use [-]."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class SerialEngine:
    """Run tasks one after the other in this process."""

    name = "serial"
    n_workers = 1

    def map(self, fn: Callable, tasks: Sequence, on_done: Callable | None = None) -> list:
        out = []
        for t in tasks:
            r = fn(t)
            if on_done is not None:
                on_done(t, r)
            out.append(r)
        return out

    def submit(self, fn: Callable, task: object) -> Future:
        """Run ``fn(task)`` now; a finished future."""
        f: Future = Future()
        try:
            f.set_result(fn(task))
        except Exception as exc:  # noqa: BLE001 - handed to the caller through the future
            f.set_exception(exc)
        return f

    def wait_first(self, futures: Sequence) -> list:
        """The futures of ``futures`` that are done (blocks until at least one is)."""
        return list(wait(futures, return_when=FIRST_COMPLETED).done)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class PoolEngine(SerialEngine):
    """A local process pool of ``n_workers`` spawned processes."""

    name = "pool"

    def __init__(self, n_workers: int | None = None):
        self.n_workers = n_workers or default_workers()
        self._pool = ProcessPoolExecutor(self.n_workers, mp_context=multiprocessing.get_context("spawn"))

    def map(self, fn: Callable, tasks: Sequence, on_done: Callable | None = None) -> list:
        futures = {self._pool.submit(fn, t): i for i, t in enumerate(tasks)}
        out: list = [None] * len(tasks)
        for f in as_completed(futures):
            i = futures[f]
            out[i] = f.result()
            if on_done is not None:
                on_done(tasks[i], out[i])
        return out

    def submit(self, fn: Callable, task: object) -> Future:
        return self._pool.submit(fn, task)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskEngine(SerialEngine):
    """Tasks as Dask futures: on a new :class:`distributed.LocalCluster` or on ``scheduler_address``.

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
            self.n_workers = n_workers or default_workers()
            self.cluster = LocalCluster(
                n_workers=self.n_workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # any free port: never clash with another cluster
                memory_limit=0,
            )
            self.client = Client(self.cluster)
        else:
            self.client = Client(scheduler_address)
            self.n_workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self.address = self.client.scheduler.address

    def map(self, fn: Callable, tasks: Sequence, on_done: Callable | None = None) -> list:
        from distributed import as_completed as dask_as_completed

        if not tasks:
            return []
        futures = self.client.map(fn, list(tasks), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list = [None] * len(tasks)
        for f in dask_as_completed(futures):
            i = index[f.key]
            out[i] = f.result()
            if on_done is not None:
                on_done(tasks[i], out[i])
        return out

    def submit(self, fn: Callable, task: object):  # type: ignore[no-untyped-def]
        return self.client.submit(fn, task, pure=False)

    def wait_first(self, futures: Sequence) -> list:
        from distributed import wait as dask_wait

        return list(dask_wait(list(futures), return_when="FIRST_COMPLETED").done)

    def close(self) -> None:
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
