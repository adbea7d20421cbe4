"""FastAPI dependencies as ``Annotated`` aliases: settings, service, solver, metrics, storage health and
authorisation.

Authorisation: a bearer token (see :mod:`api.auth`) with scope ``read``, ``write`` or ``admin`` (ordered),
bound to feeders. A token not bound to the feeder in the path (or, when registering a feeder, in the body)
gets 403 whether or not that feeder exists, so tokens cannot probe other feeders.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Query, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from api.auth import Principal, authenticate
from api.observability import Metrics
from api.schemas import Identifier
from api.service import Service
from api.settings import Settings
from api.solver_runner import SolveFn, SolverRunner, default_solve
from api.store.health import StorageHealth


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_service(request: Request) -> Service:
    return request.app.state.service


def get_runner(request: Request) -> SolverRunner:
    return request.app.state.runner


def get_metrics(request: Request) -> Metrics:
    return request.app.state.metrics


def get_storage(request: Request) -> StorageHealth:
    return request.app.state.storage


def get_solve_fn() -> SolveFn:
    """The solver entry point; tests override this dependency with stubs."""
    return default_solve


SettingsDep = Annotated[Settings, Depends(get_settings)]
ServiceDep = Annotated[Service, Depends(get_service)]
RunnerDep = Annotated[SolverRunner, Depends(get_runner)]
MetricsDep = Annotated[Metrics, Depends(get_metrics)]
SolveFnDep = Annotated[SolveFn, Depends(get_solve_fn)]
StorageDep = Annotated[StorageHealth, Depends(get_storage)]
#: Paging of the list routes: items per page and the first item's offset.
LimitQuery = Annotated[int, Query(ge=1, le=1000)]
OffsetQuery = Annotated[int, Query(ge=0, le=1_000_000_000)]

_bearer = HTTPBearer(auto_error=False, description="API key created with `pvdr api-key create`.")


def get_principal(
    service: ServiceDep, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
) -> Principal:
    challenge = {"WWW-Authenticate": "Bearer"}
    if credentials is None or not credentials.credentials:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "a bearer token is required", headers=challenge)
    with service.factory() as session:
        principal = authenticate(session, credentials.credentials)
    if principal is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "invalid, revoked or expired token", headers=challenge
        )
    return principal


def require_scope(scope: str) -> Callable[[Principal], Principal]:
    def check(principal: Annotated[Principal, Depends(get_principal)]) -> Principal:
        if not principal.has_scope(scope):
            raise HTTPException(status.HTTP_403_FORBIDDEN, f"this token lacks the {scope!r} scope")
        return principal

    return check


ReadPrincipal = Annotated[Principal, Depends(require_scope("read"))]
WritePrincipal = Annotated[Principal, Depends(require_scope("write"))]
AdminPrincipal = Annotated[Principal, Depends(require_scope("admin"))]

FeederIdPath = Annotated[Identifier, Path(description="Feeder id.")]


def check_feeder_access(principal: Principal, feeder_id: str) -> str:
    """``feeder_id`` if ``principal`` is bound to it; 403 otherwise, whether or not the feeder exists."""
    if not principal.may_access(feeder_id):
        raise HTTPException(status.HTTP_403_FORBIDDEN, f"this token is not bound to feeder {feeder_id!r}")
    return feeder_id


def readable_feeder(feeder_id: FeederIdPath, principal: ReadPrincipal) -> str:
    return check_feeder_access(principal, feeder_id)


def writable_feeder(feeder_id: FeederIdPath, principal: WritePrincipal) -> str:
    return check_feeder_access(principal, feeder_id)


ReadableFeeder = Annotated[str, Depends(readable_feeder)]
WritableFeeder = Annotated[str, Depends(writable_feeder)]
