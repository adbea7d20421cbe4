"""Feeders: each feeder's configuration (JSON of :class:`api.schemas.FeederConfig`) and its version."""

from __future__ import annotations

import datetime as dt
import json

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from api import schemas as s
from api.db import FeederRow
from api.problems import Conflict, NotFound


def feeder_public(row: FeederRow) -> s.FeederPublic:
    """The stored feeder as the API shows it."""
    cfg = json.loads(row.config_json)
    return s.FeederPublic(
        feeder_id=row.feeder_id,
        config_version=row.config_version,
        created_at=row.created_at,
        updated_at=row.updated_at,
        **cfg,
    )


class FeederStore:
    """The feeders table within one session."""

    def __init__(self, session: Session) -> None:
        self.session = session

    def require(self, feeder_id: str, for_update: bool = False) -> FeederRow:
        """The feeder's row; :class:`api.problems.NotFound` if it is not registered.

        ``for_update`` locks the row until the transaction ends (PostgreSQL; SQLite has one writer anyway).
        """
        row = self.session.get(FeederRow, feeder_id, with_for_update=for_update)
        if row is None:
            raise NotFound(f"feeder {feeder_id!r} is not registered")
        return row

    def add(self, body: s.FeederCreate, now: dt.datetime) -> FeederRow:
        """Add a new feeder at version 1 (not yet committed); :class:`api.problems.Conflict` if it exists."""
        if self.session.get(FeederRow, body.feeder_id) is not None:
            raise Conflict(f"feeder {body.feeder_id!r} already exists; use PUT to update it")
        row = FeederRow(
            feeder_id=body.feeder_id,
            config_json=json.dumps(body.model_dump(mode="json", exclude={"feeder_id"})),
            config_version=1,
            created_at=now,
            updated_at=now,
        )
        self.session.add(row)
        return row

    def replace(self, feeder_id: str, body: s.FeederUpdate, now: dt.datetime) -> FeederRow:
        """Replace the feeder's configuration and increment its version (concurrent updates queue up)."""
        row = self.require(feeder_id, for_update=True)
        row.config_json = json.dumps(body.model_dump(mode="json"))
        row.config_version += 1
        row.updated_at = now
        return row

    def page(self, allowed: frozenset[str] | None, limit: int, offset: int) -> tuple[list[FeederRow], int]:
        """``(rows, total)``: up to ``limit`` feeders from ``offset`` by id, among ``allowed`` (``None``:
        all)."""
        q = select(FeederRow)
        cq = select(func.count()).select_from(FeederRow)
        if allowed is not None:
            q = q.where(FeederRow.feeder_id.in_(allowed))
            cq = cq.where(FeederRow.feeder_id.in_(allowed))
        total = int(self.session.scalar(cq) or 0)
        rows = self.session.scalars(q.order_by(FeederRow.feeder_id).limit(limit).offset(offset)).all()
        return list(rows), total
