"""Liveness (no auth; 503 when the solver pool stays down), readiness and Prometheus metrics."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from api.deps import MetricsDep, ReadPrincipal, RunnerDep, ServiceDep, StorageDep
from api.problems import problem_responses
from api.schemas import Health, Readiness

router = APIRouter(tags=["health"])


@router.get(
    "/healthz",
    response_model=Health,
    summary="Liveness: the process answers and its solver pool is not down for good",
    responses={503: {"model": Health, "description": "Not live: restart the service"}},
)
async def healthz(runner: RunnerDep, response: Response) -> Health:
    if runner.live():
        return Health()
    response.status_code = 503
    return Health(status="error")


@router.get(
    "/readyz",
    response_model=Readiness,
    summary="Readiness: database writable, solver pool up",
    responses={503: {"model": Readiness, "description": "Not ready"}, **problem_responses(401, 403)},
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
    summary="Prometheus metrics",
    response_class=Response,
    responses={
        200: {"content": {"text/plain": {"schema": {"type": "string"}}}},
        **problem_responses(401, 403),
    },
)
def metrics(_: ReadPrincipal, m: MetricsDep) -> Response:
    return Response(generate_latest(m.registry), media_type=CONTENT_TYPE_LATEST)
