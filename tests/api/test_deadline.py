"""Every hour gets an answer: optimum, incumbent, previous plan or safe rule, each path forced by a stub."""

from __future__ import annotations

import dataclasses
import threading
import time

import pytest

from api.deps import get_solve_fn
from controller.result import SolveStatus
from tests.api.conftest import control_body, quick_solve

URL = "/v1/feeders/f1/control-requests"


@pytest.fixture
def release():
    ev = threading.Event()
    yield ev
    ev.set()  # let stalled stub threads finish


def _use(env, fn):
    env.app.dependency_overrides[get_solve_fn] = lambda: fn


def _stalling(release):
    def solve(problem, options):
        release.wait(20.0)
        return quick_solve(problem, options)

    return solve


def _post(env, hour, deadline_s=None, **kw):
    body = control_body(hour, **kw)
    if deadline_s is not None:
        body["deadline_s"] = deadline_s
    t0 = time.monotonic()
    r = env.client.post(URL, json=body, headers=env.h())
    assert r.status_code == 201, r.text
    return r.json(), time.monotonic() - t0


def test_stalled_solver_without_plan_gives_safe_rule_within_deadline(feeder, release):
    _use(feeder, _stalling(release))
    body, elapsed = _post(feeder, 8, deadline_s=1.0)
    d = body["diagnostics"]
    assert d["decision_source"] == "safe_rule" and d["fallback_used"] and d["status"] == "timeout"
    assert elapsed < 1.5
    assert d["solver_time_limit_s"] < 1.0
    metrics = feeder.client.get("/metrics", headers=feeder.h()).text
    assert 'pvdr_fallbacks_total{source="safe_rule"} 1.0' in metrics
    assert 'pvdr_errors_total{kind="solver_timeout"} 1.0' in metrics


def test_stalled_solver_with_plan_gives_previous_plan(feeder, release):
    first, _ = _post(feeder, 8)
    _use(feeder, _stalling(release))
    second, elapsed = _post(feeder, 9, deadline_s=1.0)
    assert second["diagnostics"]["decision_source"] == "previous_plan" and elapsed < 1.5
    # the previous plan's heater states are followed where they stay safe
    assert second["plan"]["ewh"][0]["on"][:6] == first["plan"]["ewh"][0]["on"][6:12]
    assert (
        'pvdr_fallbacks_total{source="previous_plan"} 1.0'
        in feeder.client.get("/metrics", headers=feeder.h()).text
    )


def test_incumbent_at_time_limit_is_used(feeder):
    def incumbent(problem, options):
        return dataclasses.replace(quick_solve(problem, options), status=SolveStatus.FEASIBLE, mip_gap=0.05)

    _use(feeder, incumbent)
    body, _ = _post(feeder, 8)
    d = body["diagnostics"]
    assert d["decision_source"] == "incumbent" and not d["fallback_used"] and d["mip_gap"] == 0.05


def test_no_incumbent_falls_back(feeder):
    def none(problem, options):
        return dataclasses.replace(
            quick_solve(problem, options), status=SolveStatus.NO_SOLUTION, schedule=None
        )

    _post(feeder, 8)
    _use(feeder, none)
    body, _ = _post(feeder, 9)
    assert body["diagnostics"]["decision_source"] == "previous_plan"
    assert body["diagnostics"]["status"] == "no_solution"


def test_solver_crash_falls_back_never_500(feeder):
    def boom(problem, options):
        raise RuntimeError("solver exploded")

    _use(feeder, boom)
    body, _ = _post(feeder, 8)
    d = body["diagnostics"]
    assert d["decision_source"] == "safe_rule" and d["status"] == "error"
    assert any("exploded" in w for w in d["warnings"])


def test_solver_gets_time_limit_inside_deadline(feeder):
    seen = {}

    def record(problem, options):
        seen["limit"] = options.time_limit_s
        return quick_solve(problem, options)

    _use(feeder, record)
    _post(feeder, 8, deadline_s=2.0)
    assert 0.0 < seen["limit"] < 2.0


def test_deadline_above_maximum_rejected(feeder):
    body = control_body(8) | {"deadline_s": 1e4}
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "#/deadline_s"


def test_health_and_readiness_stay_responsive_while_solving(feeder, release):
    _use(feeder, _stalling(release))
    result = {}

    def slow_request():
        result["r"] = feeder.client.post(URL, json=control_body(8) | {"deadline_s": 3.0}, headers=feeder.h())

    t = threading.Thread(target=slow_request)
    t.start()
    time.sleep(0.3)
    try:
        for _ in range(3):
            t0 = time.monotonic()
            assert feeder.client.get("/healthz").status_code == 200
            assert feeder.client.get("/readyz", headers=feeder.h()).json()["status"] == "ready"
            assert time.monotonic() - t0 < 0.5
        assert t.is_alive()  # the solve was still running
    finally:
        t.join(10.0)
    assert result["r"].status_code == 201


def test_metrics_count_requests_latency_and_solve_time(feeder):
    _post(feeder, 8)
    text = feeder.client.get("/metrics", headers=feeder.h()).text
    assert (
        'pvdr_http_requests_total{method="POST",route="/v1/feeders/{feeder_id}/control-requests",status="201"}'
        in text
    )
    assert "pvdr_http_request_duration_seconds_bucket" in text
    assert "pvdr_solve_duration_seconds_count 1.0" in text
    assert 'pvdr_control_decisions_total{source="optimal"} 1.0' in text


@pytest.mark.slow
def test_process_pool_solves_and_recovers_from_a_dead_worker(tmp_path):
    import asyncio

    from api.solver_runner import SolverRunner
    from controller.problem import SolverOptions
    from tests.api.conftest import die, quick_solve
    from tests.controller.test_fallback import _problem

    runner = SolverRunner("process", 1)
    runner.start()
    try:
        ok = asyncio.run(runner.run(quick_solve, _problem(), SolverOptions(), 30.0))
        assert ok.status == "ok" and ok.result.schedule is not None
        dead = asyncio.run(runner.run(die, _problem(), SolverOptions(), 30.0))
        assert dead.status == "error" and "solver worker died" in dead.error
        again = asyncio.run(runner.run(quick_solve, _problem(), SolverOptions(), 30.0))
        assert again.status == "ok" and runner.healthy() and runner.restarts == 1
    finally:
        runner.close()


def _asgi_post_slow_body(app, path: str, headers: dict[str, str], body: bytes, delay_s: float):
    """POST straight through the ASGI interface with the body arriving ``delay_s`` after the headers;
    returns (status, seconds from the start to the response start)."""
    import asyncio

    async def go() -> tuple[int, float]:
        sent = False
        started: dict[str, float] = {}
        t0 = time.monotonic()

        async def receive():
            nonlocal sent
            if sent:
                await asyncio.sleep(3600)
            sent = True
            await asyncio.sleep(delay_s)
            return {"type": "http.request", "body": body, "more_body": False}

        async def send(message):
            if message["type"] == "http.response.start":
                started["status"] = message["status"]
                started["t"] = time.monotonic() - t0

        raw = [(k.lower().encode(), v.encode()) for k, v in headers.items()]
        scope = {
            "type": "http",
            "asgi": {"version": "3.0"},
            "http_version": "1.1",
            "method": "POST",
            "scheme": "http",
            "path": path,
            "raw_path": path.encode(),
            "query_string": b"",
            "root_path": "",
            "headers": [*raw, (b"content-type", b"application/json"), (b"host", b"test")],
            "client": ("127.0.0.1", 1),
            "server": ("test", 80),
        }
        await app(scope, receive, send)
        return int(started["status"]), started["t"]

    return asyncio.run(go())


def test_deadline_counts_from_arrival_including_a_slow_body(feeder, release):
    """The body arrives 1.2 s after the headers and the solver stalls: the answer (from the fallback)
    still comes within the 2 s deadline, counted from the request's arrival, not from the handler's start."""
    import json

    _use(feeder, _stalling(release))
    body = json.dumps(control_body(8) | {"deadline_s": 2.0}).encode()
    status, elapsed_s = _asgi_post_slow_body(feeder.app, URL, feeder.h(), body, delay_s=1.2)
    assert status == 201
    assert 1.2 < elapsed_s < 2.0 + 0.15


def test_queued_solve_gets_the_time_left_and_the_answer_keeps_the_deadline(tmp_path):
    """One worker, two jobs: the second waits for the first (1 s) and its solver is given only the time
    left to the shared 2 s deadline, a fraction of it; both answers come within the deadline (the stub
    keeps to its limit, as HiGHS does)."""
    import asyncio

    from api.solver_runner import SolverRunner
    from controller.problem import SolverOptions
    from tests.controller.test_fallback import _problem

    limits: list[float] = []

    def slow(problem, options):
        limits.append(options.time_limit_s)
        time.sleep(min(1.0, options.time_limit_s))
        return quick_solve(problem, options)

    async def both():
        t0 = time.monotonic()
        outs = await asyncio.gather(
            runner.run(slow, _problem(), SolverOptions(time_limit_s=60.0), 2.0, 0.5),
            runner.run(slow, _problem(), SolverOptions(time_limit_s=60.0), 2.0, 0.5),
        )
        return outs, time.monotonic() - t0

    runner = SolverRunner("thread", 1)
    runner.start()
    try:
        (first, second), elapsed_s = asyncio.run(both())
    finally:
        runner.close()
    assert first.status == "ok" and second.status == "ok"
    assert elapsed_s < 2.0 + 0.1
    assert limits[0] == pytest.approx(1.0, abs=0.05)  # half of the 2 s left at its start
    assert limits[1] == pytest.approx(0.5, abs=0.05)  # half of the 1 s left after waiting 1 s
