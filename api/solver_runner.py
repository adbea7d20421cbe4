"""Runs solves off the event loop (a spawn process pool or a thread pool) within a deadline.

The solver's time limit is set inside the worker from the wall-clock deadline left when the job actually
starts (queueing time counts). If the wait itself runs out (a solver that ignores its limit, a saturated
pool) the caller gets ``status="timeout"`` and falls back; the stray job finishes in the background.

A process pool whose worker dies (killed by the kernel's OOM killer, a solver crash) is broken for good in
:mod:`concurrent.futures`: the runner replaces it with a fresh, warmed pool, from a supervisor thread as
soon as the break is seen and from :meth:`SolverRunner.run` when a job meets it. The jobs of the broken
pool end with ``status="error"`` and their callers fall back. Each worker watches the service process
that started it and exits when that process is gone, so no solver outlives the service, also when the
service is SIGKILLed.
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

from controller.problem import ControlProblem, SolverOptions
from controller.result import SolveResult

SolveFn = Callable[[ControlProblem, SolverOptions], SolveResult]

#: Default share of the time left when a solve starts that the solver gets as its time limit [-].
DEFAULT_TIME_FRACTION = 0.9

#: Below this time budget the solver is not started at all [s].
MIN_SOLVER_TIME_S = 0.05

#: How often a worker checks that the service process that started it still runs [s].
PARENT_POLL_S = 0.5

#: Exit code of a worker that ends because the service process is gone [-].
ORPHAN_EXIT_CODE = 70

#: How often the supervisor thread looks for a broken process pool [s].
SUPERVISE_POLL_S = 0.2

#: How long the pool may stay unable to take work before the service reports itself not live [s].
LIVENESS_GRACE_S = 30.0

_log = logging.getLogger("pvdr.api")


def default_solve(problem: ControlProblem, options: SolverOptions) -> SolveResult:
    """The production solver, :func:`controller.solve.solve` (imported lazily in the worker)."""
    from controller.solve import solve

    return solve(problem, options)


#: Niceness added to solver processes so request handling and health checks keep the CPU they need.
WORKER_NICENESS = 15


def watch_parent(parent_pid: int, poll_s: float = PARENT_POLL_S) -> threading.Thread:
    """Start a daemon thread that ends this process once ``parent_pid`` is no longer its parent.

    A process whose parent dies is re-parented (to init or a subreaper), so ``os.getppid()`` changes
    however the parent ended, SIGKILL included. The check runs every ``poll_s`` [s]; the exit is
    ``os._exit(ORPHAN_EXIT_CODE)``, without cleanup, as the parent that would collect results is gone.
    """

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(ORPHAN_EXIT_CODE)

    thread = threading.Thread(target=watch, name="pvdr-parent-watch", daemon=True)
    thread.start()
    return thread


def _init_worker(parent_pid: int) -> None:
    watch_parent(parent_pid)
    try:
        os.nice(WORKER_NICENESS)
    except OSError:  # not permitted on this platform: run at normal priority
        pass


def _warm() -> bool:
    """Import the solver stack in a fresh worker so the first real request does not pay for it."""
    try:
        import controller.solve  # noqa: F401
    except ImportError:
        return False
    return True


def run_in_worker(
    solve_fn: SolveFn,
    problem: ControlProblem,
    options: SolverOptions,
    deadline_wall_s: float,
    time_fraction: float = DEFAULT_TIME_FRACTION,
) -> tuple[SolveResult | None, float, float]:
    """Worker body: ``(result or None when no time was left, time limit given [s], wall time [s])``.

    The solver's time limit is ``time_fraction`` of the time from now to ``deadline_wall_s`` (a
    ``time.time()`` value [s]), and at most ``options.time_limit_s``; the rest covers the solver's
    overshoot and the way back to the caller.
    """
    start = time.time()
    budget_s = (deadline_wall_s - start) * time_fraction
    if budget_s < MIN_SOLVER_TIME_S:
        return None, 0.0, 0.0
    result = solve_fn(problem, replace(options, time_limit_s=min(budget_s, options.time_limit_s)))
    return result, budget_s, time.time() - start


#: How a solve in the pool ended: answered, out of time, not started (no time left), failed.
RunStatus = Literal["ok", "timeout", "skipped", "error"]


@dataclass(frozen=True)
class RunOutcome:
    """What came back: ``status`` is ``ok``, ``timeout``, ``skipped`` (no time left) or ``error``."""

    status: RunStatus
    result: SolveResult | None
    time_limit_s: float
    elapsed_s: float
    error: str | None = None


def _exit_codes(pool: cf.Executor) -> dict[int, int]:
    """Exit codes of the pool's worker processes that have ended, by pid (empty for a thread pool)."""
    procs = getattr(pool, "_processes", None) or {}
    return {pid: p.exitcode for pid, p in dict(procs).items() if p.exitcode is not None}


def _broken(pool: cf.Executor) -> bool:
    """Whether ``pool`` refuses work because one of its workers died."""
    return bool(getattr(pool, "_broken", False))


class SolverRunner:
    """A pool of solver workers shared by all requests of one app.

    Parameters
    ----------
    kind : ``"process"`` (a spawn process pool, watched by a supervisor thread) or ``"thread"``.
    workers : size of the pool [-].
    liveness_grace_s : how long the pool may be unable to take work before :meth:`live` is ``False`` [s].
    supervise_poll_s : how often the supervisor thread looks for a broken process pool [s].

    Attributes
    ----------
    restarts : broken pools replaced (a worker died, or none could be spawned), since the runner was made
        [-].
    """

    def __init__(
        self,
        kind: str = "thread",
        workers: int = 2,
        liveness_grace_s: float = LIVENESS_GRACE_S,
        supervise_poll_s: float = SUPERVISE_POLL_S,
    ):
        self.kind = kind
        self.workers = workers
        self.liveness_grace_s = liveness_grace_s
        self.supervise_poll_s = supervise_poll_s
        self.restarts = 0
        self._pool: cf.Executor | None = None
        self._lock = threading.Lock()
        self._supervisor: threading.Thread | None = None
        self._stop = threading.Event()
        self._down_since: float | None = None  # time.monotonic() since the pool cannot be opened [s]

    def _make_pool(self) -> cf.Executor:
        """A new pool; a process pool has its workers spawned and warming up."""
        if self.kind != "process":
            return cf.ThreadPoolExecutor(max_workers=self.workers, thread_name_prefix="pvdr-solve")
        pool = cf.ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=(os.getpid(),),
        )
        try:
            for _ in range(self.workers):
                pool.submit(_warm)
        except (OSError, cf.BrokenExecutor):
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        return pool

    def _open(self) -> None:
        """Open a pool (the caller holds the lock); on failure remember since when none could be opened."""
        try:
            self._pool = self._make_pool()
        except (OSError, cf.BrokenExecutor) as exc:
            if self._down_since is None:
                self._down_since = time.monotonic()
                _log.error("solver pool cannot be started: %s", exc)
            return
        self._down_since = None

    def _replace(self, broken: cf.Executor) -> cf.Executor | None:
        """Replace ``broken`` by a new pool unless that happened already; return the pool now open."""
        with self._lock:
            if self._pool is broken:
                self._pool = None
                dead = _exit_codes(broken)
                broken.shutdown(wait=False, cancel_futures=True)
                self.restarts += 1
                _log.warning(
                    "solver pool broken (a worker died; exit codes by pid, negative = signal: %s): "
                    "replaced (%d so far)",
                    dead,
                    self.restarts,
                )
                self._open()
            return self._pool

    def _supervise(self, stop: threading.Event) -> None:
        """Replace a broken pool, or retry opening one, every ``supervise_poll_s`` until ``stop``."""
        while not stop.wait(self.supervise_poll_s):
            pool = self._pool
            if pool is not None and _broken(pool):
                self._replace(pool)
            elif pool is None:
                with self._lock:
                    if self._pool is None and not stop.is_set():
                        self._open()

    def start(self) -> None:
        """Open the pool and, for a process pool, start its supervisor; a no-op when running."""
        with self._lock:
            if self._pool is None:
                self._open()
            if self.kind == "process" and self._supervisor is None:
                self._stop = threading.Event()
                self._supervisor = threading.Thread(
                    target=self._supervise, args=(self._stop,), name="pvdr-pool-supervisor", daemon=True
                )
                self._supervisor.start()

    def healthy(self) -> bool:
        """Whether the pool can take work now (open, and no worker of it died)."""
        pool = self._pool
        return pool is not None and not _broken(pool)

    def live(self) -> bool:
        """``False`` when no pool could be opened for longer than ``liveness_grace_s``, or the supervisor
        thread of a started process pool has ended: states the runner does not leave by itself."""
        if self._supervisor is not None and not self._supervisor.is_alive():
            return False
        down = self._down_since
        return down is None or time.monotonic() - down <= self.liveness_grace_s

    def close(self) -> None:
        """Stop the supervisor and shut the pool down without waiting for running jobs."""
        self._stop.set()
        with self._lock:
            pool, self._pool = self._pool, None
            self._supervisor = None
            self._down_since = None
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)

    def _submit(
        self,
        solve_fn: SolveFn,
        problem: ControlProblem,
        options: SolverOptions,
        deadline_wall_s: float,
        time_fraction: float,
    ) -> tuple[cf.Executor, cf.Future[tuple[SolveResult | None, float, float]]]:
        """Submit :func:`run_in_worker` to the open pool, replacing a pool found broken once.

        Raises ``RuntimeError`` (no pool open), :class:`concurrent.futures.BrokenExecutor` or ``OSError``.
        """
        pool = self._pool
        for attempt in (1, 2):
            if pool is None:
                raise RuntimeError("no solver pool is open")
            try:
                return pool, pool.submit(
                    run_in_worker, solve_fn, problem, options, deadline_wall_s, time_fraction
                )
            except (cf.BrokenExecutor, OSError):
                if attempt == 2:
                    raise
                pool = self._replace(pool)
        raise AssertionError("unreachable")

    async def run(
        self,
        solve_fn: SolveFn,
        problem: ControlProblem,
        options: SolverOptions,
        wait_s: float,
        time_fraction: float = DEFAULT_TIME_FRACTION,
    ) -> RunOutcome:
        """Solve within ``wait_s`` [s] from now; a failure of any kind is an outcome, never an exception.

        A job waits in the pool's queue while every worker is busy; the solver it then runs gets
        ``time_fraction`` of the time left to ``wait_s`` as its limit, and a job whose time ran out in
        the queue is not started.
        """
        if wait_s < MIN_SOLVER_TIME_S:
            return RunOutcome("skipped", None, 0.0, 0.0)
        t0 = time.monotonic()
        deadline_wall_s = time.time() + wait_s
        self.start()
        try:
            pool, fut = self._submit(solve_fn, problem, options, deadline_wall_s, time_fraction)
        except (cf.BrokenExecutor, OSError, RuntimeError) as exc:
            return RunOutcome("error", None, wait_s, time.monotonic() - t0, f"solver pool unavailable: {exc}")
        try:
            result, limit_s, elapsed_s = await asyncio.wait_for(
                asyncio.wrap_future(fut), timeout=max(0.0, wait_s - (time.monotonic() - t0))
            )
        except TimeoutError:
            return RunOutcome("timeout", None, wait_s, time.monotonic() - t0)
        except cf.BrokenExecutor as exc:  # its worker died (killed, solver crash): a new pool takes over
            replaced = self._replace(pool) is not None
            error = f"solver worker died ({exc}); " + (
                "the solver pool was restarted" if replaced else "no new solver pool could be started"
            )
            return RunOutcome("error", None, wait_s, time.monotonic() - t0, error)
        except Exception as exc:  # noqa: BLE001 - any solver failure becomes a fallback, never a 500
            return RunOutcome("error", None, wait_s, time.monotonic() - t0, f"{type(exc).__name__}: {exc}")
        if result is None:
            return RunOutcome("skipped", None, 0.0, 0.0)
        return RunOutcome("ok", result, limit_s, elapsed_s)
