"""`pvdr api-key create|list|revoke` and the alembic migrations (which must match the SQLAlchemy tables;
an existing database upgrades and keeps its keys)."""

from __future__ import annotations

import datetime as dt
import hashlib

import pytest
import sqlalchemy as sa
import typer
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from api import db
from api.auth import authenticate
from api.cli import register
from api.main import create_app
from tests.api.conftest import BOTH_BACKENDS, make_settings


def _app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def main() -> None:
        """root"""

    register(app)
    return app


@BOTH_BACKENDS
def test_api_key_create_prints_a_working_token(database_url):
    url = database_url
    runner = CliRunner()
    res = runner.invoke(
        _app(), ["api-key", "create", "--feeder", "f1", "--scope", "write", "--database-url", url]
    )
    assert res.exit_code == 0, res.output
    token = res.stdout.strip().splitlines()[0]
    engine = db.make_engine(url)
    with db.make_sessionmaker(engine)() as session:
        principal = authenticate(session, token)
    assert principal is not None and principal.scope == "write" and principal.feeders == {"f1"}
    bad = runner.invoke(_app(), ["api-key", "create", "--database-url", url])
    assert bad.exit_code != 0
    admin = runner.invoke(_app(), ["api-key", "create", "--admin", "--database-url", url])
    with db.make_sessionmaker(engine)() as session:
        p = authenticate(session, admin.stdout.strip().splitlines()[0])
    assert p is not None and p.scope == "admin" and p.may_access("anything")
    engine.dispose()


@BOTH_BACKENDS
def test_migrations_match_the_tables(database_url):
    engine = db.make_engine(database_url)
    db.upgrade(engine)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), db.Base.metadata)
    engine.dispose()
    assert diff == []


def _token_of(res) -> str:
    return res.stdout.strip().splitlines()[0]


def test_api_key_list_and_revoke(tmp_path):
    url = f"sqlite:///{tmp_path / 'k.sqlite'}"
    runner = CliRunner()
    cli = _app()
    tokens = [
        _token_of(
            runner.invoke(cli, ["api-key", "create", "--admin", "--name", "boot", "--database-url", url])
        ),
        _token_of(
            runner.invoke(
                cli, ["api-key", "create", "--feeder", "f1", "--feeder", "f2", "--database-url", url]
            )
        ),
        _token_of(
            runner.invoke(
                cli, ["api-key", "create", "--feeder", "f1", "--expires", "30d", "--database-url", url]
            )
        ),
    ]
    key_ids = [t.split("_", 2)[1] for t in tokens]
    res = runner.invoke(cli, ["api-key", "list", "--database-url", url])
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert lines[0].split() == ["id", "scope", "feeders", "name", "created", "expires", "revoked"]
    rows = {line.split()[0]: line.split() for line in lines[1:]}
    assert set(rows) == set(key_ids)
    assert rows[key_ids[0]][1:4] == ["admin", "*", "boot"] and rows[key_ids[0]][5:] == ["-", "-"]
    assert rows[key_ids[1]][1:3] == ["read", "f1,f2"]
    assert rows[key_ids[2]][5].endswith("Z") and rows[key_ids[2]][5] > rows[key_ids[2]][4]
    engine = db.make_engine(url)
    with db.make_sessionmaker(engine)() as session:
        digests = [row.secret_sha256 for row in session.query(db.ApiKeyRow).all()]
    assert not any(x in res.output for x in digests + [t.split("_", 2)[2] for t in tokens])

    res = runner.invoke(cli, ["api-key", "revoke", key_ids[1], "--database-url", url])
    assert res.exit_code == 0, res.output
    with db.make_sessionmaker(engine)() as session:
        assert authenticate(session, tokens[1]) is None
        assert authenticate(session, tokens[0]) is not None and authenticate(session, tokens[2]) is not None
    listed = runner.invoke(cli, ["api-key", "list", "--database-url", url]).stdout
    assert next(line for line in listed.splitlines() if line.startswith(key_ids[1])).split()[-1].endswith("Z")
    again = runner.invoke(cli, ["api-key", "revoke", key_ids[1], "--database-url", url])
    assert again.exit_code == 0 and "already" in again.output
    unknown = runner.invoke(cli, ["api-key", "revoke", "0123456789abcdef", "--database-url", url])
    assert unknown.exit_code == 2 and "KEY_ID" in unknown.output and "0123456789abcdef" in unknown.output
    engine.dispose()


@pytest.mark.parametrize(
    ("expires", "words"),
    [
        ("soon", "neither"),
        ("2027-01-01T00:00:00", "UTC offset"),
        ("2020-01-01T00:00:00Z", "future"),
        ("0h", "neither"),
    ],
)
def test_api_key_create_rejects_a_bad_expiry(tmp_path, expires, words):
    url = f"sqlite:///{tmp_path / 'k.sqlite'}"
    res = CliRunner().invoke(
        _app(), ["api-key", "create", "--feeder", "f1", "--expires", expires, "--database-url", url]
    )
    assert res.exit_code == 2 and "--expires" in res.output and words in res.output, res.output
    assert not (tmp_path / "k.sqlite").exists()


def test_api_key_create_with_an_absolute_expiry(tmp_path):
    url = f"sqlite:///{tmp_path / 'k.sqlite'}"
    args = [
        "api-key",
        "create",
        "--feeder",
        "f1",
        "--expires",
        "2100-01-01T01:00:00+01:00",
        "--database-url",
        url,
    ]
    res = CliRunner().invoke(_app(), args)
    assert res.exit_code == 0, res.output
    assert "expires 2100-01-01T00:00:00Z" in res.output
    engine = db.make_engine(url)
    with db.make_sessionmaker(engine)() as session:
        token = _token_of(res)
        row = session.get(db.ApiKeyRow, token.split("_", 2)[1])
        assert row is not None and row.expires_at == dt.datetime(2100, 1, 1, tzinfo=dt.UTC)
        assert authenticate(session, token, now=dt.datetime(2099, 12, 31, 23, 59, tzinfo=dt.UTC)) is not None
        assert authenticate(session, token, now=dt.datetime(2100, 1, 1, tzinfo=dt.UTC)) is None
    engine.dispose()


def test_a_0001_database_upgrades_and_keeps_its_keys(tmp_path):
    url = f"sqlite:///{tmp_path / 'old.sqlite'}"
    engine = db.make_engine(url)
    db.upgrade(engine, "0001")
    secret = "s" * 43
    with engine.begin() as conn:
        conn.execute(
            sa.text(
                "INSERT INTO api_keys"
                " (key_id, secret_sha256, name, scope, feeders_json, created_at, revoked) "
                "VALUES (:k, :d, 'old', 'admin', '[\"*\"]', '2026-12-01 00:00:00', 0), "
                "(:k2, :d, 'gone', 'read', '[\"f1\"]', '2026-12-01 00:00:00', 1)"
            ),
            {
                "k": "00000000000000aa",
                "k2": "00000000000000bb",
                "d": hashlib.sha256(secret.encode()).hexdigest(),
            },
        )
    engine.dispose()
    app = create_app(make_settings(tmp_path, database_url=url))  # migrations at start-up
    with TestClient(app) as client:
        h = {"Authorization": f"Bearer pvdr_00000000000000aa_{secret}"}
        r = client.get("/v1/api-keys", headers=h)
        assert r.status_code == 200, r.text
        keys = {k["key_id"]: k for k in r.json()["items"]}
        assert keys["00000000000000aa"]["name"] == "old" and keys["00000000000000aa"]["expires_at"] is None
        assert keys["00000000000000aa"]["created_at"].startswith("2026-12-01T00:00:00")
        assert keys["00000000000000bb"]["revoked"] is True and keys["00000000000000bb"]["revoked_at"] is None
        gone = {"Authorization": f"Bearer pvdr_00000000000000bb_{secret}"}
        assert client.get("/readyz", headers=gone).status_code == 401
    with sa.create_engine(url).connect() as conn:
        revision = conn.execute(sa.text("SELECT version_num FROM alembic_version")).scalar_one()
    assert revision == "0003_control_claims"  # the newest migration
