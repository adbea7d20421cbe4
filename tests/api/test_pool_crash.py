"""A solver worker that dies (SIGKILL, as the OOM killer or a segfault ends it) costs one fallback answer:
the pool is replaced, readiness and liveness say so, and the next hours are solved again; the workers of a
SIGKILLed ``pvdr serve`` end with it.

Every test here runs a spawn process pool (or a ``pvdr serve`` subprocess), so all are marked slow. Waits
are polls with generous deadlines; no test asserts how fast anything happens.
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import psutil
import pytest
from fastapi.testclient import TestClient

from api.auth import create_api_key
from api.client import ControllerClient
from api.deps import get_solve_fn
from api.launch import kill_service
from api.main import create_app
from api.schemas import ControlRequestCreate, FeederCreate
from api.solver_runner import SolverRunner
from tests.api.conftest import (
    DAY,
    PRICES,
    Env,
    control_body,
    feeder_config,
    make_settings,
    needs_pvdr,
    quick_solve,
    register_feeders,
    report_pid_then_stall,
    service_files,
    start_service,
)

pytestmark = pytest.mark.slow

URL = "/v1/feeders/f1/control-requests"
#: Deadline of every control request here: room for a fresh worker to spawn and import [s].
DEADLINE_S = 30.0
#: How long a poll waits for a state the service reaches by itself [s].
WAIT_S = 60.0


def _until(cond: Callable[[], bool], what: str, timeout_s: float = WAIT_S) -> None:
    t_end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > t_end:
            raise AssertionError(f"not within {timeout_s:g} s: {what}")
        time.sleep(0.1)


@contextlib.contextmanager
def _pool_service(tmp_path: Path, **runner_attrs: float) -> Iterator[Env]:
    """The app with a one-worker process pool (``runner_attrs`` set on its runner before it starts) and
    feeder f1 registered with the day's prices."""
    app = create_app(make_settings(tmp_path, solver_executor="process", solver_workers=1))
    app.dependency_overrides[get_solve_fn] = lambda: quick_solve
    for name, value in runner_attrs.items():
        setattr(app.state.runner, name, value)
    _, admin = create_api_key(app.state.service.factory, "admin", ["*"], "admin")
    with TestClient(app) as client:
        yield register_feeders(Env(app, client, admin, {}), ("f1",))


def _runner(env: Env) -> SolverRunner:
    return env.app.state.runner  # type: ignore[attr-defined]


def _control(env: Env, hour: int) -> dict:
    r = env.client.post(URL, json=control_body(hour) | {"deadline_s": DEADLINE_S}, headers=env.h())
    assert r.status_code == 201, r.text
    return r.json()["diagnostics"]


def _readiness(env: Env) -> tuple[int, dict]:
    r = env.client.get("/readyz", headers=env.h())
    return r.status_code, r.json()


def _ready_after(env: Env, restarts: int) -> bool:
    code, body = _readiness(env)
    return code == 200 and body.get("solver_pool_restarts") == restarts


def _kill_workers() -> list[int]:
    """SIGKILL every spawn worker of this process (seen from outside, as the OOM killer sees them)."""
    pids = []
    for child in psutil.Process().children():
        with contextlib.suppress(psutil.Error):  # a child that ended meanwhile
            if child.status() != psutil.STATUS_ZOMBIE and any("spawn_main" in a for a in child.cmdline()):
                pids.append(child.pid)
    assert pids, "the pool has no running worker"
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    return pids


def test_a_request_meeting_a_pool_broken_while_idle_is_solved_on_a_new_pool(tmp_path):
    # the supervisor is kept out of the way: the request itself meets the broken pool
    with _pool_service(tmp_path, supervise_poll_s=3600.0) as env:
        assert _control(env, 8)["decision_source"] == "optimal"
        _kill_workers()
        _until(lambda: _readiness(env)[0] == 503, "readyz reports the broken pool")
        assert _readiness(env)[1]["solver_pool"] == "error"
        assert _control(env, 9)["decision_source"] == "optimal"
        assert _readiness(env) == (
            200,
            {
                "status": "ready",
                "database": "ok",
                "solver_pool": "ok",
                "solver_pool_restarts": 1,
                "database_detail": None,
            },
        )
        assert env.client.get("/healthz").status_code == 200


def test_the_supervisor_replaces_a_pool_whose_idle_worker_was_killed(tmp_path):
    with _pool_service(tmp_path) as env:
        assert _control(env, 8)["decision_source"] == "optimal"
        _kill_workers()
        _until(lambda: _ready_after(env, restarts=1), "readyz reports a replaced, ready pool")
        assert _control(env, 9)["decision_source"] == "optimal"


def test_a_worker_killed_mid_solve_gives_a_flagged_fallback_within_the_deadline(tmp_path):
    pid_path = tmp_path / "worker.pid"
    with _pool_service(tmp_path) as env:
        assert _control(env, 8)["decision_source"] == "optimal"
        stall = functools.partial(report_pid_then_stall, str(pid_path))
        env.app.dependency_overrides[get_solve_fn] = lambda: stall
        answer: dict[str, object] = {}

        def request() -> None:
            t0 = time.monotonic()
            answer["diag"] = _control(env, 9)
            answer["elapsed_s"] = time.monotonic() - t0

        thread = threading.Thread(target=request)
        thread.start()
        try:
            _until(lambda: pid_path.exists() and pid_path.read_text() != "", "the solve started")
            os.kill(int(pid_path.read_text()), signal.SIGKILL)
        finally:
            thread.join(2 * DEADLINE_S)
        diag = answer["diag"]
        assert isinstance(diag, dict) and isinstance(answer["elapsed_s"], float)
        assert diag["decision_source"] == "previous_plan" and diag["fallback_used"]
        assert diag["status"] == "error"
        assert any("solver worker died" in w for w in diag["warnings"]), diag["warnings"]
        assert answer["elapsed_s"] < DEADLINE_S
        env.app.dependency_overrides[get_solve_fn] = lambda: quick_solve
        assert _control(env, 10)["decision_source"] == "optimal"
        assert _readiness(env)[1]["solver_pool_restarts"] == 1


def test_liveness_fails_while_no_pool_can_be_opened_and_recovers_after(tmp_path, monkeypatch):
    with _pool_service(tmp_path, liveness_grace_s=0.0) as env:
        assert env.client.get("/healthz").json() == {"status": "ok"}

        def no_processes() -> None:
            raise OSError("Resource temporarily unavailable")

        monkeypatch.setattr(_runner(env), "_make_pool", no_processes)
        _kill_workers()
        _until(lambda: env.client.get("/healthz").status_code == 503, "healthz reports the pool down")
        assert env.client.get("/healthz").json() == {"status": "error"}
        assert _readiness(env)[0] == 503
        diag = _control(env, 8)
        assert diag["decision_source"] == "safe_rule" and diag["status"] == "error"
        assert any("solver pool unavailable" in w for w in diag["warnings"]), diag["warnings"]
        monkeypatch.undo()
        _until(lambda: env.client.get("/healthz").status_code == 200, "healthz reports the pool back")
        _until(lambda: _readiness(env)[0] == 200, "readyz reports the pool back")
        assert _control(env, 9)["decision_source"] == "optimal"


def _gone(proc: psutil.Process) -> bool:
    try:
        return not proc.is_running() or proc.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


@needs_pvdr
def test_solver_workers_end_with_a_sigkilled_service(tmp_path):
    url, token, _, log = service_files(tmp_path)
    proc, base_url = start_service(url, log, PVDR_SOLVER_EXECUTOR="process", PVDR_SOLVER_WORKERS="2")
    children: list[psutil.Process] = []
    try:
        with httpx.Client(base_url=base_url, timeout=WAIT_S) as http:
            client = ControllerClient(http, token)
            client.register_feeder(FeederCreate.model_validate(feeder_config("f1")))
            client.put_prices("f1", DAY, PRICES)
            body = control_body(8) | {"deadline_s": DEADLINE_S}
            client.control("f1", ControlRequestCreate.model_validate(body))
        children = psutil.Process(proc.pid).children(recursive=True)
        assert children, "the service started no solver worker"
        os.kill(proc.pid, signal.SIGKILL)  # the service alone, as the OOM killer would
        proc.wait(WAIT_S)
        _until(lambda: all(_gone(c) for c in children), "every solver worker ended", timeout_s=30.0)
    finally:
        kill_service(proc)
        for child in children:
            with contextlib.suppress(psutil.NoSuchProcess):
                child.kill()
