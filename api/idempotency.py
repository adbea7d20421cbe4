"""When a control request repeats a stored one: its content hash and the replay-or-conflict rules.

A request is answered once per feeder and hour. A repeat with the same content (same hash) replays the
stored answer; a different request under the same Idempotency-Key or for the same hour, or one for an hour
older than the last answered, is a :class:`api.problems.Conflict`.
"""

from __future__ import annotations

import datetime as dt
import hashlib

from api.problems import Conflict
from api.schemas import ControlRequestCreate, unused_fields


def request_sha256(body: ControlRequestCreate) -> str:
    """Hex SHA-256 of the request's content: the start in UTC, then the body in field order.

    The deadline is left out, and the optional fields the request leaves unused
    (:func:`api.schemas.unused_fields`); the start is taken in UTC, so one hour written with different
    offsets is one request.
    """
    canon = body.model_dump_json(exclude={"deadline_s", "interval_start", *unused_fields(body)})
    start_iso = body.interval_start.astimezone(dt.UTC).isoformat()
    return hashlib.sha256(f"{start_iso}|{canon}".encode()).hexdigest()


def check_key_reuse(stored_sha256: str, request_sha256: str, idempotency_key: str) -> None:
    """Raise :class:`api.problems.Conflict` if the key's stored answer is of a different request."""
    if stored_sha256 != request_sha256:
        raise Conflict(f"Idempotency-Key {idempotency_key!r} was used for a different control request")


def check_hour_reuse(
    stored_sha256: str, request_sha256: str, interval_start_utc: dt.datetime, control_request_id: str
) -> None:
    """Raise :class:`api.problems.Conflict` if the hour's stored answer is of a different request."""
    if stored_sha256 != request_sha256:
        raise Conflict(
            f"a different control request for {interval_start_utc.isoformat()} was already answered "
            f"(control_request_id {control_request_id})"
        )


def check_order(last_start_utc: dt.datetime | None, interval_start_utc: dt.datetime) -> None:
    """Raise :class:`api.problems.Conflict` if the request's hour is older than the last answered one."""
    if last_start_utc is not None and last_start_utc > interval_start_utc:
        raise Conflict(
            f"interval_start {interval_start_utc.isoformat()} is older than the last answered hour "
            f"{last_start_utc.isoformat()}"
        )
