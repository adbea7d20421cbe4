"""api.idempotency: the request's content hash and the replay-or-conflict rules."""

from __future__ import annotations

import datetime as dt

import pytest

from api.idempotency import check_hour_reuse, check_key_reuse, check_order, request_sha256
from api.problems import Conflict
from tests.api.conftest import at_hour
from tests.api.helpers import request


def test_the_hash_ignores_the_deadline_and_the_offset_of_the_start():
    body = request(8)
    same = body.model_copy(
        update={"deadline_s": 2.0, "interval_start": body.interval_start.astimezone(dt.UTC)}
    )
    assert request_sha256(same) == request_sha256(body)
    assert len(request_sha256(body)) == 64
    assert request_sha256(request(8, soc_kwh=12.5)) != request_sha256(body)
    assert request_sha256(request(9)) != request_sha256(body)


def test_same_content_passes_different_content_conflicts():
    start = at_hour(8).astimezone(dt.UTC)
    check_key_reuse("a", "a", "k")
    check_hour_reuse("a", "a", start, "rid")
    with pytest.raises(Conflict, match="Idempotency-Key 'k' was used for a different control request"):
        check_key_reuse("a", "b", "k")
    with pytest.raises(
        Conflict, match=r"for 2026-06-01T07:00:00\+00:00 was already answered \(control_request_id rid\)"
    ):
        check_hour_reuse("a", "b", start, "rid")


def test_an_hour_older_than_the_last_answered_conflicts():
    start = at_hour(8).astimezone(dt.UTC)
    check_order(None, start)
    check_order(start, start)
    check_order(start - dt.timedelta(hours=1), start)
    with pytest.raises(Conflict, match="is older than the last answered hour 2026-06-01T08:00:00"):
        check_order(start + dt.timedelta(hours=1), start)
