"""One solve per feeder hour: concurrent twins of a request wait for the claim holder's answer, a
different request for a claimed hour gets the 409 once the answer is stored, and a claim left by a dead
holder is taken over after it expires. On SQLite and PostgreSQL."""

from __future__ import annotations

import datetime as dt
import threading
import time
import uuid

from api import db
from api.clock import now_utc
from api.deps import get_solve_fn
from tests.api.conftest import BOTH_BACKENDS, at_hour, control_body, quick_solve

URL = "/v1/feeders/f1/control-requests"


def _counting(calls: list[float], hold_s: float):
    """A solver stand-in that notes each call and takes ``hold_s`` [s]."""

    def solve(problem, options):
        calls.append(time.monotonic())
        time.sleep(hold_s)
        return quick_solve(problem, options)

    return solve


def _post_all(env, bodies: list[dict]) -> list:
    out: list = [None] * len(bodies)

    def go(i: int) -> None:
        out[i] = env.client.post(URL, json=bodies[i], headers=env.h())

    threads = [threading.Thread(target=go, args=(i,)) for i in range(len(bodies))]
    for t in threads:
        t.start()
        time.sleep(0.05)
    for t in threads:
        t.join(30.0)
    return out


@BOTH_BACKENDS
def test_concurrent_twins_are_solved_once_and_get_one_answer(feeder):
    calls: list[float] = []
    feeder.app.dependency_overrides[get_solve_fn] = lambda: _counting(calls, 0.6)
    out = _post_all(feeder, [control_body(8)] * 3)
    assert len(calls) == 1
    assert sorted(r.status_code for r in out) == [200, 200, 201]
    assert out[0].json() == out[1].json() == out[2].json()
    with feeder.app.state.service.factory() as session:
        assert session.query(db.ControlClaimRow).count() == 0  # the answer cleared the hour's claim


@BOTH_BACKENDS
def test_a_different_request_for_a_claimed_hour_gets_409_after_the_answer(feeder):
    calls: list[float] = []
    feeder.app.dependency_overrides[get_solve_fn] = lambda: _counting(calls, 0.6)
    out = _post_all(feeder, [control_body(8), control_body(8, soc_kwh=20.0)])
    assert sorted(r.status_code for r in out) == [201, 409]
    assert len(calls) == 1


@BOTH_BACKENDS
def test_a_claim_of_a_dead_holder_is_taken_over_when_it_expires(feeder):
    with feeder.app.state.service.factory() as session:
        session.add(
            db.ControlClaimRow(
                feeder_id="f1",
                interval_start=at_hour(8).astimezone(dt.UTC),
                claim_id=uuid.uuid4().hex,
                request_sha256="0" * 64,
                expires_at=now_utc() + dt.timedelta(seconds=0.8),
            )
        )
        session.commit()
    t0 = time.monotonic()
    r = feeder.client.post(URL, json=control_body(8) | {"deadline_s": 5.0}, headers=feeder.h())
    elapsed_s = time.monotonic() - t0
    assert r.status_code == 201, r.text
    assert r.json()["diagnostics"]["decision_source"] == "optimal"  # time was left to solve
    assert 0.7 < elapsed_s < 5.0


def test_a_failed_request_gives_its_claim_up(feeder):
    def boom(prep, answer):
        raise RuntimeError("storage broke")

    service = feeder.app.state.service
    original = service.store_control
    service.store_control = boom
    try:
        r = feeder.client.post(URL, json=control_body(8), headers=feeder.h())
        assert r.status_code == 500
    finally:
        service.store_control = original
    with service.factory() as session:
        assert session.query(db.ControlClaimRow).count() == 0
    t0 = time.monotonic()
    r = feeder.client.post(URL, json=control_body(8), headers=feeder.h())
    assert r.status_code == 201 and time.monotonic() - t0 < 2.0  # no wait for a claim of a failed request
