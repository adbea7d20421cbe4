"""Persistence: SQLAlchemy 2 tables (never the API models), the engine, and alembic migrations.

The schema is owned by the alembic migrations in ``api/migrations`` (configured programmatically, no
``alembic.ini`` needed); :func:`upgrade` applies them. Two backends:

- SQLite files get WAL journaling and a busy timeout so that the solver threads and the request handlers
  of one process can share one database (one service process per file);
- PostgreSQL (``postgresql+psycopg://``, psycopg 3; ``postgresql://`` and ``postgres://`` mean the same)
  serves any number of service processes on one database. Of concurrent requests for one feeder's hour
  only the one holding its row in ``control_claims`` solves; the unique constraints of
  ``control_requests`` keep one answer per hour and key in any case; migrations started by several
  processes at once run one after the other under an advisory lock.

Timestamps are stored as naive UTC on both (:class:`UtcDateTime`), so the server's time zone never matters.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

from sqlalchemy import (
    Boolean,
    Connection,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    create_engine,
    event,
    text,
)
from sqlalchemy.engine import Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, sessionmaker
from sqlalchemy.pool import StaticPool

MIGRATIONS_DIR = Path(__file__).with_name("migrations")

#: Key of the PostgreSQL advisory lock that serialises migrations of one database.
MIGRATION_LOCK_KEY = 0x7076_6472_6D69_6772  # "pvdrmigr"

#: URL schemes that name PostgreSQL without a driver; they get psycopg 3.
_POSTGRES_SCHEMES = ("postgresql://", "postgres://")


class UtcDateTime(TypeDecorator[dt.datetime]):
    """Timezone-aware datetimes stored as naive UTC (portable to SQLite), returned aware in UTC."""

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: object) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given to a UTC column")
        return value.astimezone(dt.UTC).replace(tzinfo=None)

    def process_result_value(self, value: dt.datetime | None, dialect: object) -> dt.datetime | None:
        return None if value is None else value.replace(tzinfo=dt.UTC)


class Base(DeclarativeBase):
    pass


class FeederRow(Base):
    __tablename__ = "feeders"

    feeder_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    config_json: Mapped[str] = mapped_column(Text)
    config_version: Mapped[int] = mapped_column(Integer, default=1)
    created_at: Mapped[dt.datetime] = mapped_column(UtcDateTime)
    updated_at: Mapped[dt.datetime] = mapped_column(UtcDateTime)


class PriceRow(Base):
    __tablename__ = "prices"

    feeder_id: Mapped[str] = mapped_column(ForeignKey("feeders.feeder_id"), primary_key=True)
    day: Mapped[str] = mapped_column(String(10), primary_key=True)
    price_json: Mapped[str] = mapped_column(Text)
    updated_at: Mapped[dt.datetime] = mapped_column(UtcDateTime)


class ControlRequestRow(Base):
    __tablename__ = "control_requests"
    __table_args__ = (
        UniqueConstraint("feeder_id", "interval_start", name="uq_control_feeder_hour"),
        UniqueConstraint("feeder_id", "idempotency_key", name="uq_control_feeder_key"),
    )

    control_request_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    feeder_id: Mapped[str] = mapped_column(ForeignKey("feeders.feeder_id"), index=True)
    interval_start: Mapped[dt.datetime] = mapped_column(UtcDateTime)
    idempotency_key: Mapped[str | None] = mapped_column(String(200), nullable=True)
    request_sha256: Mapped[str] = mapped_column(String(64))
    config_version: Mapped[int] = mapped_column(Integer)
    decision_source: Mapped[str] = mapped_column(String(20))
    response_json: Mapped[str] = mapped_column(Text)
    created_at: Mapped[dt.datetime] = mapped_column(UtcDateTime)


class ControlClaimRow(Base):
    """A feeder's hour being solved by one request (in any service process) until ``expires_at``."""

    __tablename__ = "control_claims"

    feeder_id: Mapped[str] = mapped_column(ForeignKey("feeders.feeder_id"), primary_key=True)
    interval_start: Mapped[dt.datetime] = mapped_column(UtcDateTime, primary_key=True)
    claim_id: Mapped[str] = mapped_column(String(32))
    request_sha256: Mapped[str] = mapped_column(String(64))
    expires_at: Mapped[dt.datetime] = mapped_column(UtcDateTime)


class CommandRow(Base):
    __tablename__ = "commands"
    __table_args__ = (Index("ix_commands_feeder_start", "feeder_id", "start"),)

    command_id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    feeder_id: Mapped[str] = mapped_column(ForeignKey("feeders.feeder_id"))
    control_request_id: Mapped[str] = mapped_column(ForeignKey("control_requests.control_request_id"))
    issued_at: Mapped[dt.datetime] = mapped_column(UtcDateTime)
    start: Mapped[dt.datetime] = mapped_column(UtcDateTime)
    duration_min: Mapped[int] = mapped_column(Integer)
    group_kind: Mapped[str] = mapped_column(String(8))
    group_id: Mapped[str] = mapped_column(String(64))
    ewh_on: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    pv_setpoint_kw: Mapped[float | None] = mapped_column(Float, nullable=True)
    pv_off: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    decision_source: Mapped[str] = mapped_column(String(20))


class ApiKeyRow(Base):
    __tablename__ = "api_keys"

    key_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    secret_sha256: Mapped[str] = mapped_column(String(64))
    name: Mapped[str] = mapped_column(String(200), default="")
    scope: Mapped[str] = mapped_column(String(10))
    feeders_json: Mapped[str] = mapped_column(Text)
    created_at: Mapped[dt.datetime] = mapped_column(UtcDateTime)
    revoked: Mapped[bool] = mapped_column(Boolean, default=False)
    expires_at: Mapped[dt.datetime | None] = mapped_column(UtcDateTime, nullable=True)  # None: never
    revoked_at: Mapped[dt.datetime | None] = mapped_column(UtcDateTime, nullable=True)


def normalise_url(url: str) -> str:
    """``url`` with a PostgreSQL URL without a driver (``postgresql://``, ``postgres://``) on psycopg 3."""
    for scheme in _POSTGRES_SCHEMES:
        if url.startswith(scheme):
            return "postgresql+psycopg://" + url.removeprefix(scheme)
    return url


def make_engine(url: str) -> Engine:
    """An engine for ``url``; SQLite gets WAL, a busy timeout and foreign keys."""
    url = normalise_url(url)
    if url.startswith("sqlite"):
        kw: dict[str, object] = {}
        if url in ("sqlite://", "sqlite:///:memory:") or "mode=memory" in url:
            kw["poolclass"] = StaticPool  # one shared in-memory database (tests, in-process runs)
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30.0}, **kw)

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record):  # type: ignore[no-untyped-def]
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.close()

        return engine
    return create_engine(url, pool_pre_ping=True)


def make_sessionmaker(engine: Engine) -> sessionmaker:
    return sessionmaker(engine, expire_on_commit=False)


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Apply the alembic migrations up to ``revision`` on ``engine``'s database."""
    from alembic import command
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    with engine.begin() as conn:
        _lock_migrations(conn)
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, revision)


def _lock_migrations(conn: Connection) -> None:
    """On PostgreSQL, wait for any other process migrating the database (the lock ends with the transaction).

    The next one then finds the schema at head and changes nothing.
    """
    if conn.dialect.name == "postgresql":
        conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": MIGRATION_LOCK_KEY})
