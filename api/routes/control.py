"""Control requests (hourly), the current plan and the audit log of issued commands."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Query, Response, status
from fastapi.concurrency import run_in_threadpool

from api.answer import answer_control
from api.deps import (
    MetricsDep,
    ReadableFeeder,
    RunnerDep,
    ServiceDep,
    SettingsDep,
    SolveFnDep,
    WritableFeeder,
)
from api.problems import problem_responses
from api.schemas import (
    TIME_RANGE_TEXT,
    CommandPage,
    ControlRequestCreate,
    ControlResponse,
    PlanPublic,
    Timestamp,
)

router = APIRouter(prefix="/v1/feeders/{feeder_id}", tags=["control"])


@router.post(
    "/control-requests",
    status_code=status.HTTP_201_CREATED,
    response_model=ControlResponse,
    summary="Hourly control request: measurements and forecasts in, commands for the next hour out",
    responses={
        200: {"model": ControlResponse, "description": "Repeat of an answered request: the stored answer"},
        **problem_responses(400, 401, 403, 404, 409, 413, 415, 422),
    },
)
async def create_control_request(
    feeder_id: WritableFeeder,
    body: ControlRequestCreate,
    service: ServiceDep,
    runner: RunnerDep,
    solve_fn: SolveFnDep,
    metrics: MetricsDep,
    settings: SettingsDep,
    response: Response,
    idempotency_key: Annotated[
        str | None, Header(alias="Idempotency-Key", min_length=1, max_length=200)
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
        offload=run_in_threadpool,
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
    summary="The current plan (from the last answered control request)",
    responses=problem_responses(401, 403, 404, 422),
)
def get_plan(feeder_id: ReadableFeeder, service: ServiceDep) -> PlanPublic:
    return service.get_plan(feeder_id)


@router.get(
    "/commands",
    response_model=CommandPage,
    summary="Audit log of issued commands, by step start time (start inclusive, end exclusive)",
    responses=problem_responses(401, 403, 404, 422),
)
def list_commands(
    feeder_id: ReadableFeeder,
    service: ServiceDep,
    start: Annotated[Timestamp | None, Query(description=f"RFC 3339, inclusive; {TIME_RANGE_TEXT}")] = None,
    end: Annotated[Timestamp | None, Query(description=f"RFC 3339, exclusive; {TIME_RANGE_TEXT}")] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> CommandPage:
    return service.list_commands(feeder_id, start, end, limit, offset)
