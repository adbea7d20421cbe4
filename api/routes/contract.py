"""What the OpenAPI document says of an operation: summary, description, required scope, error causes.

A route passes ``**operation(...)`` to its decorator. The scope goes to the description and to the
``x-required-scope`` extension, which ``api.main`` turns into the operation's bearer security requirement;
each error status gets its causes and a problem+json example.
"""

from __future__ import annotations

from collections.abc import Mapping
from http import HTTPStatus
from typing import Any, Literal

from api.problems import PROBLEM_MEDIA_TYPE

#: The scope an operation needs (``read < write < admin``), ``None`` for no authentication.
Scope = Literal["read", "write", "admin"] | None

#: Extension naming an operation's required scope (read by ``api.main``'s OpenAPI customisation).
SCOPE_EXTENSION = "x-required-scope"

_SCOPES_AT_LEAST = {"read": "read, write or admin", "write": "write or admin", "admin": "admin"}

_HEADERS: dict[int, dict[str, Any]] = {
    401: {"WWW-Authenticate": {"description": "`Bearer`", "schema": {"type": "string"}}},
    503: {"Retry-After": {"description": "Seconds to wait before retrying", "schema": {"type": "integer"}}},
}

#: 403 of an operation on the feeder in its path.
FEEDER_403 = (
    "The token lacks the scope, or is not bound to the feeder in the path (403 whether or not that "
    "feeder exists)."
)
#: 422 of a malformed feeder id in the path.
FEEDER_PATH_422 = "`feeder_id` in the path does not match `^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$`."

#: Causes that hold for every operation with the status (an operation's own causes come first).
COMMON_CAUSES = {
    400: "The body is not JSON or not UTF-8 (`errors[0].pointer` is `#`).",
    401: "No bearer token, or a malformed, unknown, revoked or expired one.",
    413: "The body exceeds `PVDR_MAX_BODY_BYTES` (1 000 000 bytes unless configured otherwise).",
    415: "The body is not declared as `application/json` (or `application/<x>+json`).",
    422: "Each bad field is in `errors` with its JSON Pointer (`#/query/<name>`, `#/path/<name>` for "
    "parameters); nothing is stored.",
    503: "Storage failure (database or disk): retry after `Retry-After` seconds.",
}


#: The ``detail`` of each status's problem+json example.
_EXAMPLE_DETAIL = {
    400: "the body is not valid JSON: EOF while parsing an object at character 17",
    401: "a bearer token is required",
    403: "this token is not bound to feeder 'feeder-1'",
    404: "feeder 'feeder-1' is not registered",
    409: "interval_start 2026-06-01T06:00:00+00:00 is older than the last answered hour "
    "2026-06-01T07:00:00+00:00",
    413: "request body exceeds 1000000 bytes",
    415: "the body must be application/json, got text/plain",
    422: "1 field(s) do not fit feeder 'feeder-1'",
    503: "storage failure; retry in 10 s",
}
_EXAMPLE_ISSUE = {
    "pointer": "#/p_load_forecast_kw",
    "detail": "95 values do not reach midnight (2026-06-02T00:00:00+01:00) from 2026-06-01T08:00:00+01:00: "
    "expected 96 10-minute steps",
}


def _problem(status: int, causes: str) -> dict[str, Any]:
    example: dict[str, Any] = {"type": "about:blank", "title": HTTPStatus(status).phrase, "status": status}
    if status in _EXAMPLE_DETAIL:
        example["detail"] = _EXAMPLE_DETAIL[status]
    example["errors"] = [_EXAMPLE_ISSUE] if status == 422 else []
    entry: dict[str, Any] = {
        "description": causes,
        "content": {
            PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}, "example": example}
        },
    }
    if status in _HEADERS:
        entry["headers"] = _HEADERS[status]
    return entry


def link(operation_id: str, description: str, **parameters: str) -> dict[str, Any]:
    """An OpenAPI link from an answer to the operation ``operation_id``; ``parameters`` map its parameter
    names to runtime expressions such as ``$response.body#/feeder_id``."""
    return {"operationId": operation_id, "description": description, "parameters": parameters}


def operation(
    summary: str,
    description: str,
    scope: Scope,
    errors: Mapping[int, str],
    responses: Mapping[int | str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Keyword arguments of a route decorator documenting the operation.

    Parameters
    ----------
    summary, description : the operation's one line and its text (Markdown); the scope is appended.
    scope : the token scope the operation needs, ``None`` for none.
    errors : the operation's error statuses with their causes, each followed by :data:`COMMON_CAUSES`;
        with a scope, 401 and 403 (the scope missing) are added unless given.
    responses : further (success) responses.
    """
    errors = dict(errors)
    extra: dict[str, Any] = {}
    if scope is not None:
        errors.setdefault(401, "")
        errors.setdefault(403, f"The token lacks the `{scope}` scope.")
        extra[SCOPE_EXTENSION] = scope
        description += (
            f"\n\n**Required scope:** `{scope}` (a token with scope {_SCOPES_AT_LEAST[scope]}; "
            "`read < write < admin`)."
        )
    problems = {
        code: _problem(code, " ".join(c for c in (cause, COMMON_CAUSES.get(code, "")) if c))
        for code, cause in errors.items()
    }
    return {
        "summary": summary,
        "description": description,
        "responses": {**(responses or {}), **problems},
        "openapi_extra": extra,
    }
