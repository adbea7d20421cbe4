"""Server-side domain errors and their RFC 9457 rendering (``application/problem+json``).

The service layer raises :class:`ServiceError` subclasses (never ``HTTPException``); ``api.main`` renders
them, FastAPI's validation errors and ``HTTPException`` alike, each bad field with its JSON Pointer.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from fastapi.responses import JSONResponse

PROBLEM_MEDIA_TYPE = "application/problem+json"


def pointer(loc: Iterable[str | int]) -> str:
    """RFC 6901 JSON Pointer (URI fragment form) of a location, e.g. ``#/ewh_states/0/soc_kwh``."""
    parts = [str(p).replace("~", "~0").replace("/", "~1") for p in loc]
    return "#" + "".join("/" + p for p in parts)


class ServiceError(Exception):
    """A request the service refuses; ``status`` and ``title`` go to the problem document."""

    status = 400
    title = "Bad request"

    def __init__(self, detail: str, issues: Sequence[tuple[str, str]] = ()):
        super().__init__(detail)
        self.detail = detail
        self.issues = list(issues)  # (pointer, detail)


class NotFound(ServiceError):
    status = 404
    title = "Not found"


class Conflict(ServiceError):
    status = 409
    title = "Conflict"


class InvalidInput(ServiceError):
    status = 422
    title = "Invalid input"


def problem_response(
    status: int,
    title: str,
    detail: str | None = None,
    issues: Sequence[tuple[str, str]] = (),
    instance: str | None = None,
    headers: dict[str, str] | None = None,
) -> JSONResponse:
    body: dict[str, object] = {"type": "about:blank", "title": title, "status": status}
    if detail is not None:
        body["detail"] = detail
    if instance is not None:
        body["instance"] = instance
    body["errors"] = [{"pointer": p, "detail": d} for p, d in issues]
    return JSONResponse(body, status_code=status, media_type=PROBLEM_MEDIA_TYPE, headers=headers)


_DESCRIPTIONS = {
    400: "Body that cannot be parsed (not JSON, not UTF-8)",
    401: "Missing, invalid, revoked or expired bearer token",
    403: "Token lacks the scope or is not bound to the feeder",
    404: "Unknown feeder or resource",
    409: "Conflict with stored state",
    413: "Request body too large",
    415: "Body not declared as application/json",
    422: "Invalid input; `errors` holds a JSON Pointer and a message per bad field",
    503: "Storage failure (database or disk); retry after `Retry-After` seconds",
}


def problem_responses(*codes: int) -> dict[int | str, dict[str, object]]:
    """OpenAPI ``responses`` entries documenting problem+json answers for ``codes``."""
    ref = {"$ref": "#/components/schemas/Problem"}
    return {
        c: {"description": _DESCRIPTIONS[c], "content": {PROBLEM_MEDIA_TYPE: {"schema": ref}}} for c in codes
    }
