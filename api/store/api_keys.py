"""API keys: the keys table (digests of the tokens, never the tokens), listed and revoked."""

from __future__ import annotations

import datetime as dt
import json

from sqlalchemy import select
from sqlalchemy.orm import Session

from api import schemas as s
from api.db import ApiKeyRow
from api.problems import NotFound


def key_feeders(row: ApiKeyRow) -> list[str]:
    """The feeder ids (or ``"*"``) the key is bound to."""
    return list(json.loads(row.feeders_json))


def key_public(row: ApiKeyRow) -> s.ApiKeyPublic:
    """The stored key as the API shows it (no token, no digest)."""
    fields = {name: getattr(row, name) for name in s.ApiKeyPublic.model_fields if name != "feeders"}
    return s.ApiKeyPublic(feeders=key_feeders(row), **fields)


class ApiKeyStore:
    """The API keys table within one session."""

    def __init__(self, session: Session) -> None:
        self.session = session

    def get(self, key_id: str) -> ApiKeyRow | None:
        return self.session.get(ApiKeyRow, key_id)

    def require(self, key_id: str) -> ApiKeyRow:
        """The key's row; :class:`api.problems.NotFound` if there is no such key."""
        row = self.get(key_id)
        if row is None:
            raise NotFound(f"there is no API key {key_id!r}")
        return row

    def all(self) -> list[ApiKeyRow]:
        """Every key, oldest first (ties by id)."""
        return list(self.session.scalars(select(ApiKeyRow).order_by(ApiKeyRow.created_at, ApiKeyRow.key_id)))

    def revoke(self, row: ApiKeyRow, now: dt.datetime) -> ApiKeyRow:
        """Mark the key revoked at ``now``; a key already revoked keeps its revocation time."""
        if not row.revoked:
            row.revoked = True
            row.revoked_at = now
        return row
