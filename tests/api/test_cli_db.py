"""`pvdr api-key create` and the alembic migrations (which must match the SQLAlchemy tables)."""

from __future__ import annotations

import typer
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from typer.testing import CliRunner

from api import db
from api.auth import authenticate
from api.cli import register
from tests.api.conftest import BOTH_BACKENDS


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
