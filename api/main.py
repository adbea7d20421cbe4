"""The app factory: ``create_app(settings)`` wires settings, database, solver pool, routes and middleware.

Every error leaves as RFC 9457 problem+json: storage failures (:mod:`api.store.health`) as 503 with
``Retry-After``, unhandled errors as 500 on a connection that stays open. Middleware (pure ASGI): a body
size limit (413 before the body reaches any route) and request ids + access logs + request metrics + the
500 of an unhandled error (logged with its request id).
"""

from __future__ import annotations

import json
import logging
import time
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from sqlalchemy.exc import DatabaseError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api import db
from api.observability import (
    UNMATCHED_ROUTE,
    Metrics,
    configure_logging,
    mark_arrival,
    method_label,
    request_id_var,
)
from api.problems import PROBLEM_MEDIA_TYPE, ServiceError, pointer, problem_response, problem_responses
from api.routes import control, feeders, health, keys, prices
from api.routes.contract import SCOPE_EXTENSION
from api.schemas import Problem
from api.service import Service
from api.settings import Settings
from api.solver_runner import SolverRunner
from api.store.health import RETRY_AFTER_S, StorageHealth, is_storage_failure

API_TITLE = "pvdr controller service"
API_VERSION = "1.0.0"


class BodySizeLimit:
    """Reject request bodies over ``max_bytes`` with 413 (by Content-Length, or while streaming)."""

    def __init__(self, app: ASGIApp, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_bytes):
            await self._reject(scope, receive, send)
            return
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._reject(scope, receive, send)
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _reject(self, scope: Scope, receive: Receive, send: Send) -> None:
        resp = problem_response(413, "Payload too large", f"request body exceeds {self.max_bytes} bytes")
        await resp(scope, receive, send)


class RequestContext:
    """Arrival time (:func:`api.observability.mark_arrival`), request id (``X-Request-ID``, generated when
    absent), access log and request metrics.

    An error no handler took is logged (with the request id) and answered 500 here, so the server keeps
    the connection open; one raised after the response started is re-raised (the server then closes the
    connection: the client sees a truncated answer, not a wrong one).
    """

    def __init__(self, app: ASGIApp, metrics: Metrics, logger: logging.Logger):
        self.app = app
        self.metrics = metrics
        self.logger = logger

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        mark_arrival(scope)
        headers = dict(scope.get("headers") or [])
        path = scope.get("path", "")
        rid_raw = headers.get(b"x-request-id", b"").decode("latin-1")
        rid = rid_raw if rid_raw and len(rid_raw) <= 64 and rid_raw.isprintable() else uuid.uuid4().hex
        token = request_id_var.set(rid)
        t0 = time.perf_counter()
        status_code = 500
        started = False

        async def send_with_id(message: Message) -> None:
            nonlocal status_code, started
            if message["type"] == "http.response.start":
                status_code, started = message["status"], True
                message.setdefault("headers", [])
                message["headers"] = [*message["headers"], (b"x-request-id", rid.encode("latin-1"))]
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except Exception:
            self.logger.exception("unhandled error")
            if started:
                raise
            resp = problem_response(500, "Internal server error", "see the service log", instance=path)
            await resp(scope, receive, send_with_id)
        finally:
            elapsed = time.perf_counter() - t0
            route = scope.get("route")
            route_path = getattr(route, "path", UNMATCHED_ROUTE)
            method = scope.get("method", "")
            label = method_label(method)
            self.metrics.requests.labels(method=label, route=route_path, status=str(status_code)).inc()
            self.metrics.latency.labels(method=label, route=route_path).observe(elapsed)
            if status_code >= 500:
                self.metrics.errors.labels(kind="http_5xx").inc()
            self.logger.info(
                "request",
                extra={
                    "method": method,
                    "path": path,
                    "route": route_path,
                    "status": status_code,
                    "duration_ms": round(elapsed * 1000.0, 2),
                },
            )
            request_id_var.reset(token)


def _validation_issues(exc: RequestValidationError) -> list[tuple[str, str]]:
    issues = []
    for err in exc.errors():
        loc = list(err.get("loc", ()))
        where = loc[0] if loc else "body"
        rest = loc[1:]
        ptr = pointer(rest) if where == "body" else pointer([where, *rest])
        issues.append((ptr, str(err.get("msg", "invalid"))))
    return issues


def _is_json(content_type: str | None) -> bool:
    """``application/json`` or ``application/<anything>+json`` (parameters such as charset ignored)."""
    media = (content_type or "").split(";", 1)[0].strip().lower()
    return media == "application/json" or (media.startswith("application/") and media.endswith("+json"))


async def _body_problem(request: Request, exc: RequestValidationError) -> Any | None:
    """415 for a body not declared as JSON, 400 for one that does not parse; ``None`` otherwise."""
    errors = exc.errors()
    json_error = next((e for e in errors if e.get("type") == "json_invalid"), None)
    if json_error is not None:
        where = f"at character {json_error['loc'][-1]}" if len(json_error["loc"]) > 1 else ""
        reason = json_error.get("ctx", {}).get("error", "JSON decode error")
        detail = f"the body is not valid JSON: {reason} {where}".strip()
        return problem_response(400, "Bad request", detail, [("#", detail)], instance=request.url.path)
    on_body = any(tuple(e.get("loc", ()))[:1] == ("body",) for e in errors)
    content_type = request.headers.get("content-type")
    declared_other = content_type is not None and not _is_json(content_type)
    if on_body and (declared_other or (content_type is None and await request.body())):
        detail = f"the body must be application/json, got {content_type or 'no Content-Type'}"
        return problem_response(415, "Unsupported media type", detail, instance=request.url.path)
    return None


_METHODS = ("DELETE", "GET", "HEAD", "OPTIONS", "PATCH", "POST", "PUT")


def _allowed_methods(request: Request) -> str:
    """Every method some route serves on the request's path, for the ``Allow`` header of a 405."""
    routes = request.app.router.routes
    return ", ".join(
        m for m in _METHODS if any(r.matches({**request.scope, "method": m})[0] == Match.FULL for r in routes)
    )


def _install_error_handlers(app: FastAPI, logger: logging.Logger, storage: StorageHealth) -> None:
    @app.exception_handler(RequestValidationError)
    async def on_validation(request: Request, exc: RequestValidationError) -> Any:
        body_problem = await _body_problem(request, exc)
        if body_problem is not None:
            return body_problem
        issues = _validation_issues(exc)
        return problem_response(
            422, "Invalid input", f"{len(issues)} invalid field(s)", issues, instance=request.url.path
        )

    @app.exception_handler(StarletteHTTPException)
    async def on_http(request: Request, exc: StarletteHTTPException) -> Any:
        try:
            title = HTTPStatus(exc.status_code).phrase
        except ValueError:
            title = "Error"
        headers = dict(exc.headers) if exc.headers is not None else None
        if exc.status_code == HTTPStatus.METHOD_NOT_ALLOWED:
            headers = {**(headers or {}), "Allow": _allowed_methods(request)}
        return problem_response(
            exc.status_code,
            title,
            str(exc.detail),
            instance=request.url.path,
            headers=headers,
        )

    @app.exception_handler(ServiceError)
    async def on_service(request: Request, exc: ServiceError) -> Any:
        return problem_response(exc.status, exc.title, exc.detail, exc.issues, instance=request.url.path)

    @app.exception_handler(DatabaseError)
    @app.exception_handler(OSError)
    async def on_storage(request: Request, exc: Exception) -> Any:
        if not is_storage_failure(exc):
            raise exc  # answered 500 by RequestContext
        failure = storage.record(exc)
        request.app.state.metrics.errors.labels(kind="storage").inc()
        logger.error("storage failure", exc_info=exc, extra={"reason": failure.reason})
        return problem_response(
            503,
            "Service unavailable",
            f"storage failure; retry in {RETRY_AFTER_S} s",
            instance=request.url.path,
            headers={"Retry-After": str(RETRY_AFTER_S)},
        )


_BEARER_TEXT = (
    "API key `pvdr_<key_id>_<secret>` (created with `pvdr api-key create`), sent as "
    "`Authorization: Bearer <token>`. A key has one scope, `read < write < admin` (a higher scope "
    "includes the lower ones), and is bound to feeder ids (`*`: every feeder). Each operation names the "
    "scope it needs in its security requirement and in `x-required-scope`."
)
_TAGS = [
    {"name": "health", "description": "Liveness, readiness and metrics."},
    {"name": "feeders", "description": "Register, read, list and replace feeder configurations."},
    {"name": "prices", "description": "The day's hourly spot prices of a feeder [EUR/MWh]."},
    {"name": "control", "description": "Hourly control requests, the current plan, the command audit log."},
]


def _document_security(doc: dict[str, Any]) -> None:
    """Each operation's bearer requirement names its scope (``x-required-scope``); tags described."""
    schemes = doc.setdefault("components", {}).setdefault("securitySchemes", {})
    for name, scheme in schemes.items():
        if scheme.get("scheme") == "bearer":
            scheme["description"] = _BEARER_TEXT
            for ops in doc.get("paths", {}).values():
                for op in ops.values():
                    if SCOPE_EXTENSION in op:
                        op["security"] = [{name: [op[SCOPE_EXTENSION]]}]
    doc["tags"] = _TAGS


def _openapi(app: FastAPI) -> dict[str, Any]:
    """OpenAPI 3.1 with the problem+json schema in place of FastAPI's default validation error."""
    if app.openapi_schema:
        return app.openapi_schema
    doc = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
    comps = doc.setdefault("components", {}).setdefault("schemas", {})
    problem_schema = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
    for name, sub in problem_schema.pop("$defs", {}).items():
        comps[name] = sub
    comps["Problem"] = problem_schema
    for name in ("HTTPValidationError", "ValidationError"):
        comps.pop(name, None)
    _document_security(doc)
    app.openapi_schema = doc
    return doc


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the service. ``settings`` default: read from the ``PVDR_*`` environment (validated)."""
    settings = settings if settings is not None else Settings()
    logger = configure_logging(settings.log_level)
    engine = db.make_engine(settings.database_url)
    if settings.auto_migrate:
        db.upgrade(engine)
    factory = db.make_sessionmaker(engine)
    runner = SolverRunner(settings.solver_executor, settings.solver_workers)
    metrics = Metrics()
    storage = StorageHealth()

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        runner.start()
        logger.info("service started", extra={"solver_executor": settings.solver_executor})
        try:
            yield
        finally:
            runner.close()
            engine.dispose()

    app = FastAPI(
        title=API_TITLE,
        version=API_VERSION,
        description="Hourly MPC dispatch of electric water heaters and PV curtailment for LV feeders "
        "(Li, Borsche & Andersson). Errors are RFC 9457 problem+json.",
        lifespan=lifespan,
        generate_unique_id_function=lambda route: route.name,
    )
    app.state.settings = settings
    app.state.engine = engine
    app.state.service = Service(
        factory,
        settings.deadline_default_s,
        settings.deadline_max_s,
        settings.solver_route,
        command_log=settings.command_log,
        mip_max_nodes=settings.solver_mip_max_nodes,
    )
    app.state.runner = runner
    app.state.metrics = metrics
    app.state.storage = storage
    app.include_router(health.router)
    for r in (feeders.router, prices.router, control.router, keys.router):
        app.include_router(r, responses=problem_responses(503))
    _install_error_handlers(app, logger, storage)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(RequestContext, metrics=metrics, logger=logger)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def openapi_document(settings: Settings | None = None) -> str:
    """The app's OpenAPI document as stable, pretty JSON (what ``api/openapi.json`` must contain)."""
    app = create_app(settings or Settings(database_url="sqlite://", auto_migrate=False))
    return json.dumps(app.openapi(), indent=2, sort_keys=True) + "\n"


__all__ = ["PROBLEM_MEDIA_TYPE", "create_app", "openapi_document"]
