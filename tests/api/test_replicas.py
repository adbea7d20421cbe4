"""Two `pvdr serve` replicas on one PostgreSQL database (subprocesses): any replica serves any feeder, the
same request at both at once is solved once and stored once with one answer for both, and a replica
SIGKILLed in the middle of a request leaves nothing behind that the other cannot serve (its claim on the
hour expires and the other takes it over).

The test holds a table lock to hold the replicas' writes where it needs them: at the insert of the answer
(the claim holder waits there, its twin waits for the answer) or at the insert of the command log (the
answer row is written but not committed when the replica dies).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest
from sqlalchemy import Engine, func, select, text

from api import db
from api.auth import provision_key
from api.launch import kill_service
from tests.api.conftest import DAY, PRICES, control_body, feeder_config, start_service

PVDR = Path(sys.executable).with_name("pvdr")

_WAITING = text(
    "SELECT count(*) FROM pg_stat_activity WHERE datname = current_database() AND wait_event_type = 'Lock'"
)


@contextmanager
def _holding(engine: Engine, table: str) -> Iterator[Callable[[int], None]]:
    """Block inserts into ``table`` (reads go on) until the block ends; yields ``wait_for(n)``, which
    returns once ``n`` sessions wait for the lock."""
    with engine.connect() as lock, engine.connect() as watch:
        lock.execute(text(f"LOCK TABLE {table} IN SHARE MODE"))

        def wait_for(n: int, timeout_s: float = 30.0) -> None:
            t0 = time.monotonic()
            while watch.scalar(_WAITING) != n:
                assert time.monotonic() - t0 < timeout_s, f"{n} sessions never waited for {table}"
                time.sleep(0.05)

        yield wait_for
        lock.commit()


def _counts(engine: Engine) -> tuple[int, int]:
    """Stored answers and logged commands."""
    with engine.connect() as conn:
        answers = conn.scalar(select(func.count()).select_from(db.ControlRequestRow))
        commands = conn.scalar(select(func.count()).select_from(db.CommandRow))
    return int(answers or 0), int(commands or 0)


def _solves(client: httpx.Client) -> int:
    """Solver runs of one replica (its ``pvdr_solve_duration_seconds_count``)."""
    for line in client.get("/metrics").text.splitlines():
        if line.startswith("pvdr_solve_duration_seconds_count"):
            return round(float(line.split()[-1]))
    return 0


def _control(client: httpx.Client, hour: int) -> httpx.Response:
    return client.post(
        "/v1/feeders/f1/control-requests", json=control_body(hour), headers={"Idempotency-Key": f"f1@{hour}"}
    )


@pytest.mark.slow
@pytest.mark.skipif(not PVDR.exists(), reason="pvdr entry point not installed in this environment")
@pytest.mark.parametrize("backend", ["postgresql"], indirect=True)
def test_two_replicas_on_one_database(tmp_path, database_url):
    with ThreadPoolExecutor(2) as pool:  # both start on an empty database: both migrate it
        replicas = list(pool.map(lambda i: start_service(database_url, tmp_path / f"r{i}.log"), range(2)))
    engine = db.make_engine(database_url)
    try:
        _, token = provision_key(database_url, "admin", ["*"])
        h = {"Authorization": f"Bearer {token}"}
        with (
            httpx.Client(base_url=replicas[0][1], headers=h, timeout=30.0) as a,
            httpx.Client(base_url=replicas[1][1], headers=h, timeout=30.0) as b,
            ThreadPoolExecutor(2) as pool,
        ):
            assert a.post("/v1/feeders", json=feeder_config("f1")).status_code == 201
            assert b.put(f"/v1/feeders/f1/prices/{DAY}", json={"price_eur_per_mwh": PRICES}).is_success
            assert b.get("/v1/feeders/f1").json()["feeder_id"] == "f1"

            # the same request at both: the claim holder solves and waits at the insert, the twin waits for
            # its answer; one solve, one answer stored for both
            with _holding(engine, "control_requests") as wait_for:
                twins = [pool.submit(_control, c, 8) for c in (a, b)]
                wait_for(1)
                time.sleep(0.5)  # the twin is polling by now
            out = [f.result(30.0) for f in twins]
            assert sorted(r.status_code for r in out) == [200, 201]
            assert out[0].json() == out[1].json()
            assert _counts(engine) == (1, 24)
            assert _solves(a) + _solves(b) == 1

            # a dies with the answer written but not committed: nothing of it stays, b answers
            with _holding(engine, "commands") as wait_for:
                doomed = pool.submit(_control, a, 9)
                wait_for(1)
                kill_service(replicas[0][0])
            with pytest.raises(httpx.HTTPError):
                doomed.result(30.0)
            assert _counts(engine) == (1, 24)
            r = _control(b, 9)
            assert r.status_code == 201, r.text
            assert b.get("/v1/feeders/f1/plan").json() == r.json()["plan"]
            assert _control(b, 8).json() == out[0].json()
            assert _counts(engine) == (2, 48)
    finally:
        for proc, _ in replicas:
            kill_service(proc)
        engine.dispose()
