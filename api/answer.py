"""One control request answered: validate, solve within the deadline, decide, store.

The same steps serve the HTTP route (:mod:`api.routes.control`, blocking steps in the thread pool) and the
direct in-process client (:class:`api.inprocess.DirectClient`, blocking steps inline), so both give the
same answers.
"""

from __future__ import annotations

import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

from api.schemas import ControlRequestCreate, ControlResponse
from api.service import Service
from api.solver_runner import RunOutcome, SolveFn, SolverRunner

#: Time kept back from the deadline for the fallback rule and storing the answer [s].
RESERVE_S = 0.25

#: Runs a blocking service call, e.g. :func:`starlette.concurrency.run_in_threadpool`.
Offload = Callable[..., Awaitable[Any]]


async def inline(fn: Callable[..., Any], *args: Any) -> Any:
    """An :data:`Offload` that runs ``fn`` in the calling thread."""
    return fn(*args)


@dataclass(frozen=True)
class Answer:
    """The answer, whether it replays a stored one, and the solver run (``None`` if not run)."""

    response: ControlResponse
    replayed: bool
    outcome: RunOutcome | None


async def answer_control(
    service: Service,
    runner: SolverRunner,
    solve_fn: SolveFn,
    solver_time_fraction: float,
    feeder_id: str,
    body: ControlRequestCreate,
    idempotency_key: str | None,
    offload: Offload = inline,
    arrival_s: float | None = None,
) -> Answer:
    """Answer one control request (raises :class:`api.problems.ServiceError` on bad input).

    The deadline runs from the request's arrival: reading and checking the body, waiting for a thread or
    a solver worker and preparing the problem all count. The solver may be waited for until the
    deadline less :data:`RESERVE_S`; its own time limit is ``solver_time_fraction`` of the time left when
    a worker starts it.

    Parameters
    ----------
    solver_time_fraction : share of the time left at the solver's start given to it as its limit [-].
    offload : how blocking service calls (database, problem building) are run.
    arrival_s : ``time.monotonic()`` when the request arrived [s]; default: now.
    """
    t_arrival = time.monotonic() if arrival_s is None else arrival_s
    prep = await offload(service.prepare_control, feeder_id, body, idempotency_key)
    if prep.replay is not None:
        return Answer(prep.replay, True, None)
    outcome = None
    if not prep.warnings:  # warnings at this point mean the solver cannot run (e.g. no prices)
        reserve_s = min(RESERVE_S, 0.2 * prep.deadline_s)
        wait_s = t_arrival + prep.deadline_s - reserve_s - time.monotonic()
        outcome = await runner.run(solve_fn, prep.problem, prep.options, wait_s, solver_time_fraction)
    answer = await offload(service.decide, prep, outcome)
    stored, replayed = await offload(service.store_control, prep, answer)
    return Answer(stored, replayed, outcome)
