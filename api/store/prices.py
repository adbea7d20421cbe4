"""Prices: a feeder's 24 hourly spot prices per local standard-time day [EUR/MWh]."""

from __future__ import annotations

import datetime as dt
import json

from sqlalchemy.orm import Session

from api.db import PriceRow
from api.problems import NotFound


class PriceStore:
    """The prices table within one session."""

    def __init__(self, session: Session) -> None:
        self.session = session

    def put(self, feeder_id: str, day: dt.date, price_eur_per_mwh: list[float], now: dt.datetime) -> None:
        """Store (insert or replace) the day's prices [EUR/MWh]."""
        row = self.session.get(PriceRow, (feeder_id, day.isoformat()))
        data = json.dumps(price_eur_per_mwh)
        if row is None:
            self.session.add(
                PriceRow(feeder_id=feeder_id, day=day.isoformat(), price_json=data, updated_at=now)
            )
        else:
            row.price_json = data
            row.updated_at = now

    def require(self, feeder_id: str, day: dt.date) -> PriceRow:
        """The day's row; :class:`api.problems.NotFound` if none is stored."""
        row = self.session.get(PriceRow, (feeder_id, day.isoformat()))
        if row is None:
            raise NotFound(f"no prices stored for feeder {feeder_id!r} on {day.isoformat()}")
        return row

    def day_eur_per_mwh(self, feeder_id: str, day: dt.date) -> list[float] | None:
        """The day's 24 prices [EUR/MWh], ``None`` if none are stored."""
        row = self.session.get(PriceRow, (feeder_id, day.isoformat()))
        return json.loads(row.price_json) if row is not None else None
