"""Operations: bounded metrics, feeder creation within a key's binding, storage failures, 500s and logs."""

from __future__ import annotations

import errno
import io
import json
import logging
import socket
import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import pytest
from sqlalchemy import event
from sqlalchemy.engine import Engine
from sqlalchemy.exc import DatabaseError, IntegrityError, OperationalError

from api.auth import create_api_key
from api.launch import stop_service
from api.observability import JsonFormatter
from api.service import Service
from api.store.health import RETRY_AFTER_S, describe, is_storage_failure
from api.store.prices import PriceStore
from tests.api.conftest import DAY, PRICES, Env, feeder_config, needs_pvdr, service_files, start_service


def _series(env: Env) -> int:
    """Number of samples (series) on the app's metrics registry."""
    return sum(len(m.samples) for m in env.app.state.metrics.registry.collect())


def test_invented_methods_and_paths_add_no_series(env):
    c = env.client
    c.request("BREW", "/v1/feeders", headers=env.h())
    c.request("BREW", "/no/such/path/0", headers=env.h())
    c.get("/no/such/path/0", headers=env.h())
    before = _series(env)
    for i in range(50):
        assert c.request(f"M{i}X", "/v1/feeders", headers=env.h()).status_code == 405
        assert c.request(f"Q{i}", f"/no/such/path/{i}", headers=env.h()).status_code == 404
        assert c.get(f"/v1/nothing-{i}", headers=env.h()).status_code == 404
    assert _series(env) == before
    text = c.get("/metrics", headers=env.h()).text
    assert 'method="other",route="/v1/feeders",status="405"' in text
    assert 'method="other",route="unmatched",status="404"' in text
    assert "M7X" not in text and "BREW" not in text and "nothing-" not in text


def test_bound_admin_key_creates_only_its_feeders(feeder):
    c = feeder.client
    _, bound = create_api_key(feeder.app.state.service.factory, "admin", ["f3", "f9"], "bound admin")
    h = feeder.h(bound)
    r = c.post("/v1/feeders", json=feeder_config("f3"), headers=h)
    assert r.status_code == 201, r.text
    assert c.post("/v1/feeders", json=feeder_config("f3"), headers=h).status_code == 409
    for fid in ("f1", "f4"):  # f1 exists (another tenant's), f4 does not: the same answer
        r = c.post("/v1/feeders", json=feeder_config(fid), headers=h)
        assert r.status_code == 403, r.text
        assert r.json()["detail"] == f"this token is not bound to feeder {fid!r}"
    ids = [f["feeder_id"] for f in c.get("/v1/feeders", headers=feeder.h()).json()["items"]]
    assert ids == ["f1", "f2", "f3"]


@contextmanager
def _query_only(engine: Engine) -> Iterator[None]:
    """Every connection of ``engine`` refuses writes (SQLite ``PRAGMA query_only``) inside the block."""

    def on_connect(dbapi_conn, _record):  # type: ignore[no-untyped-def]
        dbapi_conn.execute("PRAGMA query_only = ON")

    event.listen(engine, "connect", on_connect)
    engine.dispose()
    try:
        yield
    finally:
        event.remove(engine, "connect", on_connect)
        engine.dispose()


def _assert_storage_503(r: httpx.Response) -> None:
    assert r.status_code == 503, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.headers["retry-after"] == str(RETRY_AFTER_S)
    assert r.json()["title"] == "Service unavailable"


def test_read_only_database_is_503_and_not_ready(feeder):
    c, h = feeder.client, feeder.h()
    prices = {"price_eur_per_mwh": PRICES}
    with _query_only(feeder.app.state.engine):
        _assert_storage_503(c.put(f"/v1/feeders/f1/prices/{DAY.isoformat()}", json=prices, headers=h))
        _assert_storage_503(c.post("/v1/feeders", json=feeder_config("f5"), headers=h))
        assert c.get("/v1/feeders/f1", headers=h).status_code == 200  # reads still work
        r = c.get("/readyz", headers=h)
        assert r.status_code == 503
        ready = r.json()
        assert ready["status"] == "not_ready" and ready["database"] == "error"
        assert "readonly database" in ready["database_detail"]
    assert 'pvdr_errors_total{kind="storage"} 2.0' in c.get("/metrics", headers=h).text
    r = c.get("/readyz", headers=h)  # writable again, but the failure is recent
    assert r.status_code == 503 and "storage failure at " in r.json()["database_detail"]
    feeder.app.state.storage.hold_s = 0.0
    assert c.get("/readyz", headers=h).json() == {
        "status": "ready",
        "database": "ok",
        "solver_pool": "ok",
        "database_detail": None,
        "solver_pool_restarts": 0,
    }
    assert c.post("/v1/feeders", json=feeder_config("f5"), headers=h).status_code == 201


def test_disk_full_on_write_is_503_and_not_ready(feeder, monkeypatch):
    def disk_full(*_args: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(PriceStore, "put", disk_full)
    r = feeder.client.put(
        f"/v1/feeders/f1/prices/{DAY.isoformat()}", json={"price_eur_per_mwh": PRICES}, headers=feeder.h()
    )
    _assert_storage_503(r)
    ready = feeder.client.get("/readyz", headers=feeder.h())
    assert ready.status_code == 503
    assert ready.json()["database_detail"].endswith("OSError: No space left on device")


@pytest.mark.parametrize(
    ("exc", "storage"),
    [
        (OperationalError("COMMIT", {}, sqlite3.OperationalError("database or disk is full")), True),
        (DatabaseError("SELECT 1", {}, sqlite3.DatabaseError("database disk image is malformed")), True),
        (OSError(errno.EIO, "Input/output error"), True),
        (IntegrityError("INSERT", {}, sqlite3.IntegrityError("UNIQUE constraint failed")), False),
        (ConnectionResetError(), False),
        (TimeoutError(), False),
        (RuntimeError("bug"), False),
    ],
)
def test_storage_failures_are_told_apart(exc, storage):
    assert is_storage_failure(exc) is storage


def test_storage_failure_reason_has_no_sql():
    exc = OperationalError(
        "INSERT INTO prices VALUES (?)", ("secret",), sqlite3.OperationalError("disk I/O error")
    )
    assert describe(exc) == "OperationalError: disk I/O error"


@contextmanager
def _json_log_lines(logger_name: str) -> Iterator[list[dict]]:
    """The records of ``logger_name`` inside the block, as the JSON objects the service writes."""
    stream = io.StringIO()
    handler = logging.StreamHandler(stream)
    handler.setFormatter(JsonFormatter())
    logger = logging.getLogger(logger_name)
    logger.addHandler(handler)
    lines: list[dict] = []
    try:
        yield lines
    finally:
        logger.removeHandler(handler)
        lines.extend(json.loads(line) for line in stream.getvalue().splitlines())


def test_unhandled_error_is_500_logged_with_its_request_id(feeder, monkeypatch):
    def broken(*_args: object) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(Service, "get_plan", broken)
    with _json_log_lines("pvdr.api") as lines:
        r = feeder.client.get("/v1/feeders/f1/plan", headers={**feeder.h(), "X-Request-ID": "rid-500"})
    assert r.status_code == 500 and r.headers["x-request-id"] == "rid-500"
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["detail"] == "see the service log"
    errors = [line for line in lines if line["level"] == "ERROR"]
    assert [e["msg"] for e in errors] == ["unhandled error"]
    assert errors[0]["request_id"] == "rid-500" and "RuntimeError: boom" in errors[0]["exc"]


@pytest.mark.slow
@needs_pvdr
def test_pooled_client_survives_a_500_and_the_log_stays_json(tmp_path):
    url, token, _, log = service_files(tmp_path)
    db_path = tmp_path / "svc.sqlite"
    proc, base_url = start_service(url, log)
    port = int(base_url.rsplit(":", 1)[1])
    try:
        h = {"Authorization": f"Bearer {token}"}
        with httpx.Client(base_url=base_url, headers=h, timeout=10.0) as http:
            for fid in ("f1", "f2"):
                assert http.post("/v1/feeders", json=feeder_config(fid)).status_code == 201
            with sqlite3.connect(db_path) as raw:  # a stored row the service cannot read: a 500
                raw.execute("UPDATE feeders SET config_json = '{' WHERE feeder_id = 'f2'")
            ports = []
            for path, status in [("/v1/feeders/f1", 200), ("/v1/feeders/f2", 500), ("/v1/feeders/f1", 200)]:
                r = http.get(path, headers={"X-Request-ID": f"rid-{len(ports)}"})
                assert r.status_code == status, r.text
                assert r.headers.get("connection") != "close"
                ports.append(r.extensions["network_stream"].get_extra_info("socket").getsockname()[1])
                time.sleep(0.2)  # a server that drops the connection has closed it by now
            assert ports[0] == ports[1] == ports[2]  # one connection, kept open after the 500
        with socket.create_connection(("127.0.0.1", port)) as raw_sock:  # uvicorn logs a warning
            raw_sock.sendall(b"NOT HTTP\r\n\r\n")
            raw_sock.recv(1024)
    finally:
        stop_service(proc)
    lines = [json.loads(line) for line in log.read_text().splitlines()]  # every line is JSON
    errors = [line for line in lines if line["msg"] == "unhandled error"]
    assert len(errors) == 1 and errors[0]["request_id"] == "rid-1" and "JSONDecodeError" in errors[0]["exc"]
    assert any(line["logger"].startswith("uvicorn") and line["level"] == "WARNING" for line in lines)
