"""Commands of the controller service (``pvdr serve``, ``pvdr api-key create|list|revoke``,
``pvdr db upgrade``, ``pvdr openapi``), registered on the root CLI. Settings come from ``PVDR_*`` variables;
options override. Bad input exits with code 2 and a message naming the option or argument.
"""

from __future__ import annotations

import datetime as dt
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

OPENAPI_PATH = Path(__file__).with_name("openapi.json")
#: GIL switch interval of the service process [s] (Python's default: 0.005).
GIL_SWITCH_INTERVAL_S = 0.001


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
    # the event loop shares the GIL with the threads that run blocking service calls: a short switch
    # interval lets it answer /healthz between their slices (docs/api.md, "Decisions taken here")
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    uvicorn.run(
        app,
        host=host,
        port=port,
        log_config=uvicorn_log_config(),
        access_log=False,
        timeout_keep_alive=round(settings.keep_alive_s),
    )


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
    expires: Annotated[
        str | None,
        typer.Option(
            "--expires",
            help="When the key stops working: a duration from now (30d, 12h, 90m, 2w) or an ISO 8601 "
            "datetime with UTC offset (2027-01-01T00:00:00Z). Default: never.",
        ),
    ] = None,
    database_url: DbOpt = None,
) -> None:
    """Create an API key and print its token once (only its SHA-256 digest is stored)."""
    from api.auth import ALL_FEEDERS, SCOPES, create_api_key, key_database, parse_expiry
    from api.clock import now_utc

    if admin:
        scope, feeders = "admin", [ALL_FEEDERS]
    else:
        feeders = list(feeder or [])
    if scope not in SCOPES:
        raise typer.BadParameter(f"must be one of {SCOPES}", param_hint="--scope")
    if not feeders:
        raise typer.BadParameter("give at least one --feeder, or --admin", param_hint="--feeder")
    try:
        expires_at = None if expires is None else parse_expiry(expires, now_utc())
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--expires") from None
    with key_database(_settings(database_url).database_url) as factory:
        key_id, token = create_api_key(factory, scope, feeders, name, expires_at)
    typer.echo(token)
    until = "never expires" if expires_at is None else f"expires {_utc_text(expires_at)}"
    typer.echo(
        f"key {key_id}: scope {scope}, feeders {','.join(feeders)}, {until} (the token is not stored)",
        err=True,
    )


def _utc_text(when: dt.datetime | None) -> str:
    return "-" if when is None else when.astimezone(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def api_key_list(database_url: DbOpt = None) -> None:
    """List the API keys: id, scope, feeders, name, created, expires, revoked (never a token or digest)."""
    from api.auth import key_database
    from api.store.api_keys import ApiKeyStore, key_public

    with key_database(_settings(database_url).database_url) as factory, factory() as session:
        keys = [key_public(row) for row in ApiKeyStore(session).all()]
    header = ("id", "scope", "feeders", "name", "created", "expires", "revoked")
    rows = [
        (
            k.key_id,
            k.scope,
            ",".join(k.feeders),
            k.name or "-",
            _utc_text(k.created_at),
            _utc_text(k.expires_at),
            (_utc_text(k.revoked_at) if k.revoked_at is not None else "yes") if k.revoked else "-",
        )
        for k in keys
    ]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    for r in [header, *rows]:
        typer.echo("  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip())


def api_key_revoke(
    key_id: Annotated[str, typer.Argument(metavar="KEY_ID", help="Id of the key (see `pvdr api-key list`).")],
    database_url: DbOpt = None,
) -> None:
    """Revoke an API key: its token gets 401 from now on; the key stays listed as revoked."""
    from api.auth import key_database
    from api.clock import now_utc
    from api.store.api_keys import ApiKeyStore

    with key_database(_settings(database_url).database_url) as factory, factory() as session, session.begin():
        store = ApiKeyStore(session)
        row = store.get(key_id)
        if row is None:
            raise typer.BadParameter(f"there is no API key {key_id!r}", param_hint="KEY_ID")
        was_revoked = row.revoked
        store.revoke(row, now_utc())
    typer.echo(f"key {key_id} {'was already revoked' if was_revoked else 'revoked'}", err=True)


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
    keys.command("list")(api_key_list)
    keys.command("revoke")(api_key_revoke)
    app.add_typer(keys, name="api-key")
    dbs = typer.Typer(no_args_is_help=True, help="Database of the controller service.")
    dbs.command("upgrade")(db_upgrade)
    app.add_typer(dbs, name="db")
