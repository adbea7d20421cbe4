"""Prices: a feeder's 24 hourly spot prices per local standard-time day [EUR/MWh]."""

from __future__ import annotations

import datetime as dt
import json
from typing import cast

from sqlalchemy import Table
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from api.db import PriceRow
from api.problems import NotFound


class PriceStore:
    """The prices table within one session."""

    def __init__(self, session: Session) -> None:
        self.session = session

    def put(self, feeder_id: str, day: dt.date, price_eur_per_mwh: list[float], now: dt.datetime) -> None:
        """Store (insert or replace, in one statement) the day's prices [EUR/MWh]."""
        dialect = postgresql if self.session.get_bind().dialect.name == "postgresql" else sqlite
        values = {"price_json": json.dumps(price_eur_per_mwh), "updated_at": now}
        stmt = dialect.insert(cast(Table, PriceRow.__table__)).values(
            feeder_id=feeder_id, day=day.isoformat(), **values
        )
        self.session.execute(stmt.on_conflict_do_update(index_elements=["feeder_id", "day"], set_=values))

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
