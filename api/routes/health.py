"""Liveness (no auth; 503 when the solver pool stays down), readiness and Prometheus metrics."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from api.deps import MetricsDep, ReadPrincipal, RunnerDep, ServiceDep, StorageDep
from api.routes.contract import operation
from api.schemas import Health, Readiness

router = APIRouter(tags=["health"])


@router.get(
    "/healthz",
    response_model=Health,
    **operation(
        "Liveness: the process answers and its solver pool is not down for good",
        "Answers 200 while the process runs and a solver pool can be opened; 503 when no pool could be "
        "opened for 30 s or the pool's supervisor ended (restart the service). No token needed.",
        None,
        {},
        responses={503: {"model": Health, "description": "Not live: restart the service"}},
    ),
)
async def healthz(runner: RunnerDep, response: Response) -> Health:
    if runner.live():
        return Health()
    response.status_code = 503
    return Health(status="error")


@router.get(
    "/readyz",
    response_model=Readiness,
    **operation(
        "Readiness: database writable, solver pool up",
        "200 `ready` when the database grants a write transaction and had no storage failure in the last "
        "10 s and the solver pool is up; 503 `not_ready` otherwise, `database_detail` saying why.",
        "read",
        {},
        responses={503: {"model": Readiness, "description": "Not ready: the database or the solver pool"}},
    ),
)
def readyz(
    _: ReadPrincipal, service: ServiceDep, storage: StorageDep, runner: RunnerDep, response: Response
) -> Readiness:
    db_problem = storage.problem(service.factory)
    db: Literal["ok", "error"] = "ok" if db_problem is None else "error"
    pool: Literal["ok", "error"] = "ok" if runner.healthy() else "error"
    ready = db == "ok" and pool == "ok"
    if not ready:
        response.status_code = 503
    return Readiness(
        status="ready" if ready else "not_ready",
        database=db,
        solver_pool=pool,
        solver_pool_restarts=runner.restarts,
        database_detail=db_problem,
    )


@router.get(
    "/metrics",
    response_class=Response,
    **operation(
        "Prometheus metrics",
        "The service's metrics in the Prometheus text format (request counts and latencies by route, "
        "solve times, decisions, fallbacks, errors by kind).",
        "read",
        {},
        responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}},
    ),
)
def metrics(_: ReadPrincipal, m: MetricsDep) -> Response:
    return Response(generate_latest(m.registry), media_type=CONTENT_TYPE_LATEST)
