"""Runs solves off the event loop (a spawn process pool or a thread pool) within a deadline.

The solver's time limit is set inside the worker from the wall-clock deadline left when the job actually
starts (queueing time counts). If the wait itself runs out (a solver that ignores its limit, a saturated
pool) the caller gets ``status="timeout"`` and falls back; the stray job finishes in the background.
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import multiprocessing
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

from controller.problem import ControlProblem, SolverOptions
from controller.result import SolveResult

SolveFn = Callable[[ControlProblem, SolverOptions], SolveResult]

#: Below this time budget the solver is not started at all [s].
MIN_SOLVER_TIME_S = 0.05


def default_solve(problem: ControlProblem, options: SolverOptions) -> SolveResult:
    """The production solver, :func:`controller.solve.solve` (imported lazily in the worker)."""
    from controller.solve import solve

    return solve(problem, options)


#: Niceness added to solver processes so request handling and health checks keep the CPU they need.
WORKER_NICENESS = 5


def _init_worker() -> None:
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
    solve_fn: SolveFn, problem: ControlProblem, options: SolverOptions, deadline_wall_s: float
) -> tuple[SolveResult | None, float, float]:
    """Worker body: ``(result or None when no time was left, time limit given [s], wall time [s])``."""
    start = time.time()
    budget_s = (deadline_wall_s - start) * 0.9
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


class SolverRunner:
    """A pool of solver workers shared by all requests of one app."""

    def __init__(self, kind: str = "thread", workers: int = 2):
        self.kind = kind
        self.workers = workers
        self._pool: cf.Executor | None = None

    def start(self) -> None:
        if self._pool is not None:
            return
        if self.kind == "process":
            ctx = multiprocessing.get_context("spawn")
            self._pool = cf.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=ctx, initializer=_init_worker
            )
            for _ in range(self.workers):
                self._pool.submit(_warm)
        else:
            self._pool = cf.ThreadPoolExecutor(max_workers=self.workers, thread_name_prefix="pvdr-solve")

    def healthy(self) -> bool:
        return self._pool is not None and not getattr(self._pool, "_broken", False)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    async def run(
        self, solve_fn: SolveFn, problem: ControlProblem, options: SolverOptions, wait_s: float
    ) -> RunOutcome:
        """Solve within ``wait_s`` [s] from now."""
        if wait_s < MIN_SOLVER_TIME_S:
            return RunOutcome("skipped", None, 0.0, 0.0)
        self.start()
        assert self._pool is not None
        t0 = time.monotonic()
        fut = self._pool.submit(run_in_worker, solve_fn, problem, options, time.time() + wait_s)
        try:
            result, limit_s, elapsed_s = await asyncio.wait_for(asyncio.wrap_future(fut), timeout=wait_s)
        except TimeoutError:
            return RunOutcome("timeout", None, wait_s, time.monotonic() - t0)
        except cf.BrokenExecutor as exc:  # a worker died (e.g. a solver crash): start a fresh pool
            self.close()
            self.start()
            return RunOutcome("error", None, wait_s, time.monotonic() - t0, f"solver pool broken: {exc}")
        except Exception as exc:  # noqa: BLE001 - any solver failure becomes a fallback, never a 500
            return RunOutcome("error", None, wait_s, time.monotonic() - t0, f"{type(exc).__name__}: {exc}")
        if result is None:
            return RunOutcome("skipped", None, 0.0, 0.0)
        return RunOutcome("ok", result, limit_s, elapsed_s)
