"""Several service instances on one database (in-process): what the database settles between them.

Two apps on one database stand for two replicas: each has its own engine and its own in-process state, so
whatever they agree on, the database decided.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from api import db
from api.auth import create_api_key
from api.deps import get_solve_fn
from api.main import create_app
from tests.api.conftest import (
    BOTH_BACKENDS,
    DAY,
    PRICES,
    control_body,
    feeder_config,
    make_settings,
    quick_solve,
)

POSTGRES_ONLY = pytest.mark.parametrize("backend", ["postgresql"], indirect=True)


def _slow(problem, options):  # both twins are past their checks before either stores
    time.sleep(0.3)
    return quick_solve(problem, options)


@pytest.fixture
def twins(tmp_path, database_url) -> Iterator[tuple[list[TestClient], dict[str, str]]]:
    """Two apps on one fresh database, feeder f1 with prices registered through the first."""
    apps = [create_app(make_settings(tmp_path, database_url=database_url)) for _ in range(2)]
    for app in apps:
        app.dependency_overrides[get_solve_fn] = lambda: _slow
    _, token = create_api_key(apps[0].state.service.factory, "admin", ["*"])
    h = {"Authorization": f"Bearer {token}"}
    with TestClient(apps[0]) as a, TestClient(apps[1]) as b:
        assert a.post("/v1/feeders", json=feeder_config("f1"), headers=h).status_code == 201
        assert b.put(f"/v1/feeders/f1/prices/{DAY}", json={"price_eur_per_mwh": PRICES}, headers=h).is_success
        # FastAPI builds each app's routes on first use, under warnings.catch_warnings (not thread-safe:
        # two apps doing so at once can turn an ignored warning into an error); build them one at a time
        for c in (a, b):
            assert c.get("/v1/feeders/f1/plan", headers=h).status_code == 404
        yield [a, b], h


@BOTH_BACKENDS
def test_the_same_request_at_two_instances_is_stored_once(twins):
    clients, h = twins
    k = {**h, "Idempotency-Key": "f1@8"}

    def post(client: TestClient):  # type: ignore[no-untyped-def]
        return client.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=k)

    with ThreadPoolExecutor(2) as pool:
        out = list(pool.map(post, clients))
    assert sorted(r.status_code for r in out) == [200, 201]
    assert out[0].json() == out[1].json()
    assert next(r for r in out if r.status_code == 200).headers["Idempotent-Replayed"] == "true"
    for c in clients:  # either instance serves the feeder and the stored answer
        assert c.get("/v1/feeders/f1/plan", headers=h).json() == out[0].json()["plan"]
        assert c.get("/v1/feeders/f1/commands", headers=h).json()["total"] == 24


@POSTGRES_ONLY
def test_concurrent_feeder_and_price_updates_lose_nothing(twins):
    clients, h = twins
    cfg = feeder_config("f1")
    cfg.pop("feeder_id")

    def update(client: TestClient) -> None:
        for i in range(5):
            assert client.put("/v1/feeders/f1", json=cfg, headers=h).status_code == 200
            prices = {"price_eur_per_mwh": [float(i)] * 24}
            assert client.put(f"/v1/feeders/f1/prices/{DAY}", json=prices, headers=h).status_code == 200

    threads = [threading.Thread(target=update, args=(c,)) for c in clients for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30.0)
    assert clients[1].get("/v1/feeders/f1", headers=h).json()["config_version"] == 1 + 4 * 5
    assert clients[0].get(f"/v1/feeders/f1/prices/{DAY}", headers=h).json()["price_eur_per_mwh"] == [4.0] * 24


@POSTGRES_ONLY
def test_concurrent_migrations_of_one_database_run_once(database_url):
    engines = [db.make_engine(database_url) for _ in range(4)]
    try:
        with ThreadPoolExecutor(len(engines)) as pool:
            list(pool.map(db.upgrade, engines))
        with engines[0].connect() as conn:
            versions = conn.exec_driver_sql("SELECT version_num FROM alembic_version").scalars().all()
            n_feeders = conn.scalar(select(func.count()).select_from(db.FeederRow))
    finally:
        for engine in engines:
            engine.dispose()
    assert len(versions) == 1 and n_feeders == 0


def test_postgres_urls_without_a_driver_get_psycopg():
    assert db.normalise_url("postgres://u@h/d") == "postgresql+psycopg://u@h/d"
    assert db.normalise_url("postgresql://u@h/d") == "postgresql+psycopg://u@h/d"
    assert db.normalise_url("postgresql+psycopg://u@h/d") == "postgresql+psycopg://u@h/d"
    assert db.normalise_url("sqlite:///x.sqlite") == "sqlite:///x.sqlite"
