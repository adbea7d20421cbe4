"""Control requests (hourly), the current plan and the audit log of issued commands."""

from __future__ import annotations

import asyncio
import weakref
from collections.abc import Awaitable, Callable
from typing import Annotated, Any

import anyio
import anyio.to_thread
from fastapi import APIRouter, Header, Query, Request, Response, status

from api.answer import answer_control
from api.deps import (
    LimitQuery,
    MetricsDep,
    OffsetQuery,
    ReadableFeeder,
    RunnerDep,
    ServiceDep,
    SettingsDep,
    SolveFnDep,
    WritableFeeder,
)
from api.observability import arrival_monotonic_s
from api.routes.contract import FEEDER_403, FEEDER_PATH_422, link, operation
from api.schemas import (
    TIME_RANGE_TEXT,
    CommandPage,
    ControlRequestCreate,
    ControlResponse,
    PlanPublic,
    Timestamp,
)

router = APIRouter(prefix="/v1/feeders/{feeder_id}", tags=["control"])

_REPLAYED = {
    "Idempotent-Replayed": {
        "description": "`true`: the stored answer of an earlier identical request, nothing solved",
        "schema": {"type": "string", "enum": ["true"]},
    }
}
_ANSWER_LINKS = {
    "GetPlan": link("get_plan", "The current plan", feeder_id="$response.body#/feeder_id"),
    "ListCommands": link(
        "list_commands",
        "The commands issued from this hour on",
        feeder_id="$response.body#/feeder_id",
        start="$response.body#/interval_start",
    ),
}
_CONTROL_TEXT = """\
The request of one hour: the measurements at `interval_start` and the forecasts from it to midnight.

**Time rules.** `interval_start` is a full hour of the feeder's local standard time (its zone's offset
without DST, e.g. `+01:00` all year for `Europe/Zurich`), with an offset. At its local standard-time hour
`h` every series (`p_load_forecast_kw`, each `pv_forecasts[].p_kw`, each `ewh_draw_forecasts[].draw_kwh`)
has exactly `144 - 6h` values, one per 10-minute step to midnight (`x-length` in the schema). The prices
are those of its local standard-time date.

**Groups.** `ewh_states` holds every EWH group of the feeder once, `pv_forecasts` every PV group once;
every `soc_kwh` is at most its group's `soc_max_kwh`.

**Idempotency.** The content hash of a request is SHA-256 over `interval_start` (in UTC) and the rest of
the body, `deadline_s` left out. A request whose hash equals the stored answer's under the same
`Idempotency-Key` (optional header) or, when no answer is stored under that key or no key is given, for
the same hour is answered with the stored answer: 200 with `Idempotent-Replayed: true`, nothing solved
(also for an hour older than the last answered). Any other request is solved and answered 201, or 409
(below).

**Answer.** `commands` for the 6 steps of the hour, `plan` to midnight, `diagnostics` (how the answer was
produced: `decision_source` `optimal`, `incumbent`, `previous_plan` or `safe_rule`). The answer comes
within `deadline_s`; a solver that is infeasible, out of time or fails is reported there, never as an
error status. A day without stored prices is answered by the fallback chain with a warning."""


#: Worker threads that run the blocking calls of control requests at once [-]. Few threads keep the GIL
#: free for the event loop (health checks, other routes) during a burst; the solves run in the solver
#: processes, not here.
CONTROL_THREADS = 4

_limiters: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, anyio.CapacityLimiter] = (
    weakref.WeakKeyDictionary()
)


def _control_offload() -> Callable[..., Awaitable[Any]]:
    """An offload for :func:`api.answer.answer_control`: a worker thread, at most
    :data:`CONTROL_THREADS` of them for control requests in this event loop."""
    loop = asyncio.get_running_loop()
    limiter = _limiters.get(loop)
    if limiter is None:
        limiter = _limiters[loop] = anyio.CapacityLimiter(CONTROL_THREADS)

    async def run(fn: Callable[..., Any], *args: Any) -> Any:
        return await anyio.to_thread.run_sync(fn, *args, limiter=limiter)

    return run


@router.post(
    "/control-requests",
    status_code=status.HTTP_201_CREATED,
    response_model=ControlResponse,
    **operation(
        "Hourly control request: measurements and forecasts in, commands for the next hour out",
        _CONTROL_TEXT,
        "write",
        {
            400: "",
            403: FEEDER_403,
            404: "No feeder with this id is registered.",
            409: "The request conflicts with a stored answer: the `Idempotency-Key` was used for a "
            "request of different content; a request of different content for this hour was already "
            "answered; the hour is older than the feeder's last answered hour; or a concurrent request "
            "of different content for this hour was stored first. Checked after the request fits the "
            "feeder (a misfit is 422).",
            413: "",
            415: "",
            422: f"{FEEDER_PATH_422} A field of the wrong type or out of its bounds, an unknown field, "
            "`interval_start` not a full hour of the feeder's local standard time, a series not of "
            "`144 - 6h` values, an EWH or PV group missing, unknown or repeated, a `soc_kwh` above its "
            "group's `soc_max_kwh`, or a `deadline_s` above the service's maximum (60 s unless "
            "configured otherwise).",
            503: "",
        },
        responses={
            200: {
                "model": ControlResponse,
                "description": "Repeat of an answered request (same content hash): the stored answer",
                "headers": _REPLAYED,
                "links": _ANSWER_LINKS,
            },
            201: {
                "description": "Answered: the hour's commands, the plan to midnight, diagnostics",
                "links": _ANSWER_LINKS,
            },
        },
    ),
)
async def create_control_request(
    feeder_id: WritableFeeder,
    body: ControlRequestCreate,
    service: ServiceDep,
    runner: RunnerDep,
    solve_fn: SolveFnDep,
    metrics: MetricsDep,
    settings: SettingsDep,
    request: Request,
    response: Response,
    idempotency_key: Annotated[
        str | None,
        Header(
            alias="Idempotency-Key",
            min_length=1,
            max_length=200,
            description="Client key of the request (e.g. `feeder-1@2026-06-01T08:00:00+01:00`): a repeat "
            "with the same key and content replays the stored answer (200); the same key with other "
            "content is 409.",
            examples=["feeder-1@2026-06-01T08:00:00+01:00"],
        ),
    ] = None,
) -> ControlResponse:
    ans = await answer_control(
        service,
        runner,
        solve_fn,
        settings.solver_time_fraction,
        feeder_id,
        body,
        idempotency_key,
        offload=_control_offload(),
        arrival_s=arrival_monotonic_s(request.scope),
    )
    stored, outcome = ans.response, ans.outcome
    if outcome is not None and outcome.status == "ok":
        metrics.solve_time.observe(outcome.elapsed_s)
    elif outcome is not None and outcome.status in ("timeout", "error"):
        metrics.errors.labels(kind=f"solver_{outcome.status}").inc()
    if ans.replayed:
        response.status_code = status.HTTP_200_OK
        response.headers["Idempotent-Replayed"] = "true"
    else:
        source = stored.diagnostics.decision_source
        metrics.decisions.labels(source=source).inc()
        if stored.diagnostics.fallback_used:
            metrics.fallbacks.labels(source=source).inc()
    return stored


@router.get(
    "/plan",
    response_model=PlanPublic,
    **operation(
        "The current plan (from the last answered control request)",
        "The plan to midnight of the feeder's last answered control request (by hour): per step the EWH "
        "states and SoC, PV shedding and set-points and the planned transformer power.",
        "read",
        {
            403: FEEDER_403,
            404: "No feeder with this id is registered, or no control request was answered yet.",
            422: FEEDER_PATH_422,
            503: "",
        },
    ),
)
def get_plan(feeder_id: ReadableFeeder, service: ServiceDep) -> PlanPublic:
    return service.get_plan(feeder_id)


@router.get(
    "/commands",
    response_model=CommandPage,
    **operation(
        "Audit log of issued commands, by step start time (start inclusive, end exclusive)",
        "One record per group and 10-minute step commanded (the 6 steps of each answered hour), ordered by "
        "step start, filtered to `start <= step start < end`, `limit` per page from `offset`.",
        "read",
        {
            403: FEEDER_403,
            404: "No feeder with this id is registered, or this service keeps no command log "
            "(`PVDR_COMMAND_LOG=false`).",
            422: f"{FEEDER_PATH_422} `start` or `end` not RFC 3339 with offset or outside the time range, "
            "`limit` outside 1..1000 or `offset` outside 0..1e9.",
            503: "",
        },
    ),
)
def list_commands(
    feeder_id: ReadableFeeder,
    service: ServiceDep,
    start: Annotated[Timestamp | None, Query(description=f"RFC 3339, inclusive; {TIME_RANGE_TEXT}")] = None,
    end: Annotated[Timestamp | None, Query(description=f"RFC 3339, exclusive; {TIME_RANGE_TEXT}")] = None,
    limit: LimitQuery = 100,
    offset: OffsetQuery = 0,
) -> CommandPage:
    return service.list_commands(feeder_id, start, end, limit, offset)
