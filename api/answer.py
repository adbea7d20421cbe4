"""One control request answered: validate, solve within the deadline, decide, store.

The same steps serve the HTTP route (:mod:`api.routes.control`, blocking steps in the thread pool) and the
direct in-process client (:class:`api.inprocess.DirectClient`, blocking steps inline), so both give the
same answers.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

from api.clock import now_utc
from api.schemas import ControlRequestCreate, ControlResponse
from api.service import Service
from api.solver_runner import RunOutcome, SolveFn, SolverRunner

#: Time kept back from the deadline for the fallback rule and storing the answer [s].
RESERVE_S = 0.25

#: A claim outlives its request's deadline by this much before a twin may take it over [s].
CLAIM_GRACE_S = 2.0

#: How often a request whose twin holds the hour's claim looks for the twin's stored answer [s].
CLAIM_POLL_S = 0.05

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

    Only one request solves a feeder's hour at a time, in any service process: the one holding the hour's
    claim (:meth:`api.service.Service.claim_control`); a twin that arrives meanwhile waits for the stored
    answer and replays it (or gets the 409 that its different content earns), and takes the claim over if
    its holder neither answered nor gave it up by the claim's expiry (the process died).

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
    claim_id = await offload(service.claim_control, prep, _claim_expiry(t_arrival, prep.deadline_s))
    while claim_id is None:  # a twin solves this hour: its stored answer is ours (or a 409)
        await asyncio.sleep(CLAIM_POLL_S)
        prep = await offload(service.prepare_control, feeder_id, body, idempotency_key)
        if prep.replay is not None:
            return Answer(prep.replay, True, None)
        claim_id = await offload(service.claim_control, prep, _claim_expiry(t_arrival, prep.deadline_s))
    try:
        outcome = None
        if not prep.warnings:  # warnings at this point mean the solver cannot run (e.g. no prices)
            reserve_s = min(RESERVE_S, 0.2 * prep.deadline_s)
            wait_s = t_arrival + prep.deadline_s - reserve_s - time.monotonic()
            outcome = await runner.run(solve_fn, prep.problem, prep.options, wait_s, solver_time_fraction)
        answer = await offload(service.decide, prep, outcome)
        stored, replayed = await offload(service.store_control, prep, answer)
    except Exception:
        await offload(service.release_claim, prep, claim_id)
        raise
    return Answer(stored, replayed, outcome)


def _claim_expiry(t_arrival: float, deadline_s: float) -> dt.datetime:
    """When a claim made for a request that arrived at ``t_arrival`` (``time.monotonic()`` [s]) may be
    taken over: its deadline plus :data:`CLAIM_GRACE_S`, as a UTC time."""
    left_s = max(t_arrival + deadline_s - time.monotonic(), 0.0) + CLAIM_GRACE_S
    return now_utc() + dt.timedelta(seconds=left_s)
