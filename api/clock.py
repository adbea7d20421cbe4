"""The service's clock: the controller step as a duration, the current time, a feeder's standard time."""

from __future__ import annotations

import datetime as dt
from zoneinfo import ZoneInfo

from api.schemas import STEP_MIN

#: One controller step (:data:`api.schemas.STEP_MIN` minutes) as a duration.
STEP = dt.timedelta(minutes=STEP_MIN)


def now_utc() -> dt.datetime:
    """The current time, timezone-aware in UTC."""
    return dt.datetime.now(dt.UTC)


def local_standard(when: dt.datetime, timezone: str) -> dt.datetime:
    """``when`` (aware) as wall-clock time of ``timezone``'s standard time, with that fixed offset.

    No DST: every standard-time day has :data:`api.schemas.STEPS_PER_DAY` steps.
    """
    zone = ZoneInfo(timezone)
    local = when.astimezone(zone)
    std_offset = (local.utcoffset() or dt.timedelta()) - (local.dst() or dt.timedelta())
    return (when.astimezone(dt.UTC) + std_offset).replace(tzinfo=dt.timezone(std_offset))
