"""Commands of the controller service (``pvdr serve``, ``pvdr api-key create``, ``pvdr db upgrade``,
``pvdr openapi``), registered on the root CLI. Settings come from ``PVDR_*`` variables; options override.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

OPENAPI_PATH = Path(__file__).with_name("openapi.json")


def _settings(database_url: str | None, **extra: object):  # type: ignore[no-untyped-def]
    from api.settings import Settings

    kw: dict[str, Any] = {k: v for k, v in extra.items() if v is not None}  # validated by Settings
    if database_url is not None:
        kw["database_url"] = database_url
    return Settings(**kw)


DbOpt = Annotated[
    str | None, typer.Option("--database-url", help="SQLAlchemy URL (default PVDR_DATABASE_URL).")
]


def serve(
    host: Annotated[str, typer.Option(help="Address to bind.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.")] = 8000,
    database_url: DbOpt = None,
    solver_executor: Annotated[str | None, typer.Option(help="process or thread.")] = None,
    solver_workers: Annotated[int | None, typer.Option(help="Solver pool size.")] = None,
) -> None:
    """Run the controller service (uvicorn); migrations are applied at start-up."""
    import uvicorn

    from api.main import create_app
    from api.observability import uvicorn_log_config

    settings = _settings(database_url, solver_executor=solver_executor, solver_workers=solver_workers)
    app = create_app(settings)
    uvicorn.run(app, host=host, port=port, log_config=uvicorn_log_config(), access_log=False)


def db_upgrade(database_url: DbOpt = None) -> None:
    """Apply the alembic migrations to the database."""
    from api import db

    settings = _settings(database_url)
    db.upgrade(db.make_engine(settings.database_url))
    typer.echo("database at head")


def api_key_create(
    feeder: Annotated[
        list[str] | None, typer.Option("--feeder", help="Feeder id the key may touch (repeat).")
    ] = None,
    scope: Annotated[str, typer.Option(help="read, write or admin.")] = "read",
    admin: Annotated[bool, typer.Option("--admin", help="Bootstrap: admin scope on every feeder.")] = False,
    name: Annotated[str, typer.Option(help="Label stored with the key.")] = "",
    database_url: DbOpt = None,
) -> None:
    """Create an API key and print its token once (only its SHA-256 digest is stored)."""
    from api.auth import ALL_FEEDERS, SCOPES, provision_key

    if admin:
        scope, feeders = "admin", [ALL_FEEDERS]
    else:
        feeders = list(feeder or [])
    if scope not in SCOPES:
        raise typer.BadParameter(f"must be one of {SCOPES}", param_hint="--scope")
    if not feeders:
        raise typer.BadParameter("give at least one --feeder, or --admin", param_hint="--feeder")
    settings = _settings(database_url)
    key_id, token = provision_key(settings.database_url, scope, feeders, name)
    typer.echo(token)
    typer.echo(
        f"key {key_id}: scope {scope}, feeders {','.join(feeders)} (the token is not stored)", err=True
    )


def openapi(
    output: Annotated[Path, typer.Option(help="Where to write the document.")] = OPENAPI_PATH,
    check: Annotated[bool, typer.Option(help="Exit 1 if the file differs instead of writing.")] = False,
) -> None:
    """Export the app's OpenAPI document (the contract) to ``api/openapi.json``."""
    from api.main import openapi_document

    doc = openapi_document()
    if check:
        same = output.exists() and output.read_text() == doc
        typer.echo("openapi.json up to date" if same else "openapi.json differs from the app")
        raise typer.Exit(0 if same else 1)
    output.write_text(doc)
    typer.echo(f"wrote {output}")


def register(app: typer.Typer) -> None:
    """Add the service's commands to the root ``pvdr`` app."""
    app.command("serve")(serve)
    app.command("openapi")(openapi)
    keys = typer.Typer(no_args_is_help=True, help="API keys of the controller service.")
    keys.command("create")(api_key_create)
    app.add_typer(keys, name="api-key")
    dbs = typer.Typer(no_args_is_help=True, help="Database of the controller service.")
    dbs.command("upgrade")(db_upgrade)
    app.add_typer(dbs, name="db")
