"""API keys: random bearer tokens, stored as SHA-256 digests, compared in constant time.

A token reads ``pvdr_<key_id>_<secret>``; only ``key_id`` and ``sha256(secret)`` are stored, so a database
leak does not leak usable tokens. Scopes are ordered ``read < write < admin``; a key is bound to a list of
feeder ids, ``"*"`` meaning every feeder (admin bootstrap). A key may carry an expiry (compared in UTC);
a revoked or expired key authenticates no one.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import hmac
import json
import re
import secrets
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import get_args

from sqlalchemy.orm import Session, sessionmaker

from api.clock import now_utc
from api.db import ApiKeyRow
from api.schemas import Scope

SCOPES: tuple[str, ...] = get_args(Scope)
ALL_FEEDERS = "*"
TOKEN_PREFIX = "pvdr"


@dataclass(frozen=True)
class Principal:
    """The authenticated caller: key id (never the secret), scope and the feeders it may touch."""

    key_id: str
    scope: str
    feeders: frozenset[str]

    def has_scope(self, needed: str) -> bool:
        return SCOPES.index(self.scope) >= SCOPES.index(needed)

    def may_access(self, feeder_id: str) -> bool:
        return ALL_FEEDERS in self.feeders or feeder_id in self.feeders

    def may_manage(self, feeders: Iterable[str]) -> bool:
        """Whether a key bound to ``feeders`` lies within this principal's binding."""
        wanted = set(feeders)
        return ALL_FEEDERS in self.feeders or (ALL_FEEDERS not in wanted and wanted <= self.feeders)


def _digest(secret: str) -> str:
    return hashlib.sha256(secret.encode("utf-8")).hexdigest()


_DURATION = re.compile(r"^([1-9][0-9]{0,5})([wdhm])$")
_DURATION_UNITS = {"w": "weeks", "d": "days", "h": "hours", "m": "minutes"}


def parse_expiry(text: str, now: dt.datetime) -> dt.datetime:
    """The expiry ``text`` gives, in UTC: a duration from ``now`` (``30d``, ``12h``, ``90m``, ``2w``) or an
    ISO 8601 datetime with a UTC offset. ``ValueError`` if it is neither or does not lie after ``now``."""
    text = text.strip()
    match = _DURATION.match(text)
    if match is not None:
        return now.astimezone(dt.UTC) + dt.timedelta(**{_DURATION_UNITS[match[2]]: int(match[1])})
    try:
        when = dt.datetime.fromisoformat(text)
    except ValueError:
        raise ValueError(
            f"{text!r} is neither a duration (30d, 12h, 90m, 2w) nor an ISO 8601 datetime"
        ) from None
    if when.tzinfo is None:
        raise ValueError(
            f"{text!r} has no UTC offset (e.g. 2027-01-01T00:00:00Z or 2027-01-01T00:00:00+01:00)"
        )
    check_expiry(when, now)
    return when.astimezone(dt.UTC)


def check_expiry(expires_at: dt.datetime | None, now: dt.datetime) -> None:
    """``ValueError`` unless ``expires_at`` is ``None`` (never) or an aware time after ``now``."""
    if expires_at is None:
        return
    if expires_at.tzinfo is None:
        raise ValueError("the expiry needs a UTC offset")
    if expires_at <= now:
        raise ValueError(f"the expiry {expires_at.isoformat()} does not lie in the future")


def new_api_key(
    scope: str, feeders: list[str], name: str, expires_at: dt.datetime | None, now: dt.datetime
) -> tuple[ApiKeyRow, str]:
    """A new key's row (to add to a session) and its token, which is shown once and never stored."""
    if scope not in SCOPES:
        raise ValueError(f"scope must be one of {SCOPES}, got {scope!r}")
    if not feeders:
        raise ValueError("a key must be bound to at least one feeder (or '*')")
    check_expiry(expires_at, now)
    key_id = secrets.token_hex(8)
    secret = secrets.token_urlsafe(32)
    row = ApiKeyRow(
        key_id=key_id,
        secret_sha256=_digest(secret),
        name=name,
        scope=scope,
        feeders_json=json.dumps(sorted(set(feeders))),
        created_at=now,
        expires_at=expires_at,
        revoked=False,
        revoked_at=None,
    )
    return row, f"{TOKEN_PREFIX}_{key_id}_{secret}"


def create_api_key(
    factory: sessionmaker,
    scope: str,
    feeders: list[str],
    name: str = "",
    expires_at: dt.datetime | None = None,
) -> tuple[str, str]:
    """Create a key; return ``(key_id, token)``. The token is shown once and never stored."""
    row, token = new_api_key(scope, feeders, name, expires_at, now_utc())
    with factory() as session, session.begin():
        session.add(row)
    return row.key_id, token


@contextmanager
def key_database(database_url: str) -> Iterator[sessionmaker]:
    """Sessions of the database at ``database_url``, created or upgraded first (what the ``pvdr api-key``
    commands work on)."""
    from api import db

    engine = db.make_engine(database_url)
    try:
        db.upgrade(engine)
        yield db.make_sessionmaker(engine)
    finally:
        engine.dispose()


def provision_key(database_url: str, scope: str, feeders: list[str], name: str = "") -> tuple[str, str]:
    """Create or upgrade the database at ``database_url`` and add a key to it: ``(key_id, token)``.

    What the demo and the benchmarks do before starting ``pvdr serve``.
    """
    with key_database(database_url) as factory:
        return create_api_key(factory, scope, feeders, name)


def is_active(row: ApiKeyRow, now: dt.datetime) -> bool:
    """Neither revoked nor expired at ``now`` (aware; compared in UTC)."""
    return not row.revoked and row.revoked_at is None and (row.expires_at is None or now < row.expires_at)


def authenticate(session: Session, token: str, now: dt.datetime | None = None) -> Principal | None:
    """The principal of ``token`` at ``now`` (default: the current time), or ``None`` for a malformed,
    unknown, revoked, expired or wrong token."""
    parts = token.split("_", 2)
    if len(parts) != 3 or parts[0] != TOKEN_PREFIX or not parts[1] or not parts[2]:
        return None
    row = session.get(ApiKeyRow, parts[1])
    if row is None or not is_active(row, now_utc() if now is None else now):
        return None
    if not hmac.compare_digest(row.secret_sha256, _digest(parts[2])):
        return None
    return Principal(key_id=row.key_id, scope=row.scope, feeders=frozenset(json.loads(row.feeders_json)))
