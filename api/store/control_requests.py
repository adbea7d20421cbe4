"""Answered control requests: one stored answer per feeder and hour, found by hour or Idempotency-Key.

The newest answer's plan is the feeder's current plan.
"""

from __future__ import annotations

import datetime as dt

from sqlalchemy import select
from sqlalchemy.orm import Session

from api.db import ControlRequestRow


class ControlRequestStore:
    """The control_requests table within one session."""

    def __init__(self, session: Session) -> None:
        self.session = session

    def by_key(self, feeder_id: str, idempotency_key: str) -> ControlRequestRow | None:
        """The answer stored under the feeder's ``idempotency_key``."""
        return self.session.scalar(
            select(ControlRequestRow).where(
                ControlRequestRow.feeder_id == feeder_id,
                ControlRequestRow.idempotency_key == idempotency_key,
            )
        )

    def by_hour(self, feeder_id: str, interval_start_utc: dt.datetime) -> ControlRequestRow | None:
        """The answer stored for the feeder's hour starting at ``interval_start_utc``."""
        return self.session.scalar(
            select(ControlRequestRow).where(
                ControlRequestRow.feeder_id == feeder_id,
                ControlRequestRow.interval_start == interval_start_utc,
            )
        )

    def latest(self, feeder_id: str) -> ControlRequestRow | None:
        """The feeder's answer of the latest hour."""
        return self.session.scalar(
            select(ControlRequestRow)
            .where(ControlRequestRow.feeder_id == feeder_id)
            .order_by(ControlRequestRow.interval_start.desc())
            .limit(1)
        )

    def add(self, row: ControlRequestRow) -> None:
        """Add an answer and flush it (:class:`sqlalchemy.exc.IntegrityError` if its hour or key is taken)."""
        self.session.add(row)
        self.session.flush()
