"""API keys: random bearer tokens, stored as SHA-256 digests, compared in constant time.

A token reads ``pvdr_<key_id>_<secret>``; only ``key_id`` and ``sha256(secret)`` are stored, so a database
leak does not leak usable tokens. Scopes are ordered ``read < write < admin``; a key is bound to a list of
feeder ids, ``"*"`` meaning every feeder (admin bootstrap).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import hmac
import json
import secrets
from dataclasses import dataclass

from sqlalchemy.orm import Session, sessionmaker

from api.db import ApiKeyRow

SCOPES = ("read", "write", "admin")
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


def _digest(secret: str) -> str:
    return hashlib.sha256(secret.encode("utf-8")).hexdigest()


def create_api_key(factory: sessionmaker, scope: str, feeders: list[str], name: str = "") -> tuple[str, str]:
    """Create a key; return ``(key_id, token)``. The token is shown once and never stored."""
    if scope not in SCOPES:
        raise ValueError(f"scope must be one of {SCOPES}, got {scope!r}")
    if not feeders:
        raise ValueError("a key must be bound to at least one feeder (or '*')")
    key_id = secrets.token_hex(8)
    secret = secrets.token_urlsafe(32)
    with factory() as session, session.begin():
        session.add(
            ApiKeyRow(
                key_id=key_id,
                secret_sha256=_digest(secret),
                name=name,
                scope=scope,
                feeders_json=json.dumps(sorted(set(feeders))),
                created_at=dt.datetime.now(dt.UTC),
                revoked=False,
            )
        )
    return key_id, f"{TOKEN_PREFIX}_{key_id}_{secret}"


def provision_key(database_url: str, scope: str, feeders: list[str], name: str = "") -> tuple[str, str]:
    """Create or upgrade the database at ``database_url`` and add a key to it: ``(key_id, token)``.

    What ``pvdr api-key create``, the demo and the benchmarks do before starting ``pvdr serve``.
    """
    from api import db

    engine = db.make_engine(database_url)
    try:
        db.upgrade(engine)
        return create_api_key(db.make_sessionmaker(engine), scope, feeders, name)
    finally:
        engine.dispose()


def authenticate(session: Session, token: str) -> Principal | None:
    """The principal of ``token``, or ``None`` for a malformed, unknown, revoked or wrong token."""
    parts = token.split("_", 2)
    if len(parts) != 3 or parts[0] != TOKEN_PREFIX or not parts[1] or not parts[2]:
        return None
    row = session.get(ApiKeyRow, parts[1])
    if row is None or row.revoked:
        return None
    if not hmac.compare_digest(row.secret_sha256, _digest(parts[2])):
        return None
    return Principal(key_id=row.key_id, scope=row.scope, feeders=frozenset(json.loads(row.feeders_json)))
