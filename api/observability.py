"""Prometheus metrics (one registry per app) and structured JSON logs with request ids.

Every line the service writes is one JSON object: the ``pvdr.api`` logger (:func:`configure_logging`) and
uvicorn's own loggers (:func:`uvicorn_log_config`, tracebacks included) share :class:`JsonFormatter`.
"""

from __future__ import annotations

import contextvars
import datetime as dt
import json
import logging
import time
from collections.abc import Mapping, MutableMapping
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Histogram

request_id_var: contextvars.ContextVar[str] = contextvars.ContextVar("request_id", default="-")

_LATENCY_BUCKETS_S = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0)

#: HTTP methods that get their own ``method`` label; any other method is counted as ``OTHER_METHOD``.
KNOWN_METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"})
OTHER_METHOD = "other"
#: ``route`` label of requests that match no route (any unknown path).
UNMATCHED_ROUTE = "unmatched"


#: Key in the ASGI scope's ``state`` under which the request's arrival time is kept.
ARRIVAL_KEY = "arrival_monotonic_s"


def mark_arrival(scope: MutableMapping[str, Any]) -> None:
    """Note ``time.monotonic()`` [s] in the scope's ``state`` (once, by the outermost middleware)."""
    scope.setdefault("state", {}).setdefault(ARRIVAL_KEY, time.monotonic())


def arrival_monotonic_s(scope: Mapping[str, Any]) -> float | None:
    """When the request arrived (``time.monotonic()`` [s], see :func:`mark_arrival`), or ``None``."""
    value = (scope.get("state") or {}).get(ARRIVAL_KEY)
    return float(value) if isinstance(value, int | float) else None


def method_label(method: str) -> str:
    """The ``method`` label of a request: the method itself if it is a known one, else ``"other"``."""
    return method if method in KNOWN_METHODS else OTHER_METHOD


class Metrics:
    """The service's metrics on a private registry (so several apps can live in one process).

    Label values come from fixed sets (methods of :data:`KNOWN_METHODS` or ``"other"``, route
    templates or ``"unmatched"``, the status codes the app answers with), so the number of series
    is bounded whatever the requests.
    """

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter(
            "pvdr_http_requests", "HTTP requests", ["method", "route", "status"], registry=r
        )
        self.latency = Histogram(
            "pvdr_http_request_duration_seconds",
            "HTTP request latency [s]",
            ["method", "route"],
            buckets=_LATENCY_BUCKETS_S,
            registry=r,
        )
        self.solve_time = Histogram(
            "pvdr_solve_duration_seconds", "Solver wall time [s]", buckets=_LATENCY_BUCKETS_S, registry=r
        )
        self.decisions = Counter(
            "pvdr_control_decisions", "Control answers by decision source", ["source"], registry=r
        )
        self.fallbacks = Counter(
            "pvdr_fallbacks", "Control answers produced by a fallback rule", ["source"], registry=r
        )
        self.errors = Counter("pvdr_errors", "Errors by kind", ["kind"], registry=r)


class JsonFormatter(logging.Formatter):
    """One JSON object per line: time, level, logger, message, request id and any ``extra`` fields."""

    _STD = set(logging.LogRecord("", 0, "", 0, "", None, None).__dict__) | {"message", "asctime"}

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, object] = {
            "ts": dt.datetime.fromtimestamp(record.created, dt.UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname,
            "logger": record.name,
            "msg": record.getMessage(),
            "request_id": request_id_var.get(),
        }
        for key, value in record.__dict__.items():
            if key not in self._STD and not key.startswith("_"):
                out[key] = value
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out, default=str)


def configure_logging(level: str) -> logging.Logger:
    logger = logging.getLogger("pvdr.api")
    logger.setLevel(level)
    if not any(getattr(h, "_pvdr", False) for h in logger.handlers):
        handler = logging.StreamHandler()
        handler.setFormatter(JsonFormatter())
        handler._pvdr = True  # type: ignore[attr-defined]
        logger.addHandler(handler)
        logger.propagate = False
    return logger


def uvicorn_log_config(level: str = "WARNING") -> dict[str, object]:
    """``logging.config.dictConfig`` of uvicorn's loggers (``log_config`` of ``uvicorn.run``): JSON lines
    on stderr at ``level``."""
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"json": {"()": JsonFormatter}},
        "handlers": {
            "json": {"class": "logging.StreamHandler", "formatter": "json", "stream": "ext://sys.stderr"}
        },
        "loggers": {
            "uvicorn": {"handlers": ["json"], "level": level, "propagate": False},
            "uvicorn.error": {"level": level},
            "uvicorn.access": {"level": level},
        },
    }
