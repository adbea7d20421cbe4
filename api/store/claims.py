"""Control claims: which request solves a feeder's hour, held in the database so every replica sees it.

The first request of an hour inserts the claim (primary key: feeder and hour); a twin that arrives while
the claim is live waits for the answer instead of solving again. A claim whose holder did not answer by
``expires_at`` (the process died) is taken over by a compare-and-swap update. Storing the answer deletes
the hour's claim in the same transaction.
"""

from __future__ import annotations

import datetime as dt

from sqlalchemy import delete, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from api.db import ControlClaimRow


class ControlClaimStore:
    """The control_claims table within one session."""

    def __init__(self, session: Session) -> None:
        self.session = session

    def take(self, row: ControlClaimRow, now_utc: dt.datetime) -> bool:
        """Insert the claim ``row``, or take over the hour's claim if it expired before ``now_utc``;
        commits and returns whether ``row.claim_id`` now holds the hour."""
        try:
            self.session.add(row)
            self.session.commit()
            return True
        except IntegrityError:
            self.session.rollback()
        taken = self.session.execute(
            update(ControlClaimRow)
            .where(
                ControlClaimRow.feeder_id == row.feeder_id,
                ControlClaimRow.interval_start == row.interval_start,
                ControlClaimRow.expires_at < now_utc,
            )
            .values(claim_id=row.claim_id, request_sha256=row.request_sha256, expires_at=row.expires_at)
            .execution_options(synchronize_session=False)
        )
        self.session.commit()
        return bool(getattr(taken, "rowcount", 0) == 1)

    def clear_hour(self, feeder_id: str, interval_start_utc: dt.datetime) -> None:
        """Delete the hour's claim, whoever holds it (the hour is answered); not committed."""
        self.session.execute(
            delete(ControlClaimRow).where(
                ControlClaimRow.feeder_id == feeder_id, ControlClaimRow.interval_start == interval_start_utc
            )
        )

    def release(self, feeder_id: str, interval_start_utc: dt.datetime, claim_id: str) -> None:
        """Delete the claim if ``claim_id`` still holds it, and commit."""
        self.session.execute(
            delete(ControlClaimRow).where(
                ControlClaimRow.feeder_id == feeder_id,
                ControlClaimRow.interval_start == interval_start_utc,
                ControlClaimRow.claim_id == claim_id,
            )
        )
        self.session.commit()
