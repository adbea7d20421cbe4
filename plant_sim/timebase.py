"""The simulator's clock: minute, control-step and year constants, and local times as datetimes.

The data and the plant run in minutes of local standard time (a fixed UTC offset, no daylight saving);
the controller plans in 10-minute steps.
"""

from __future__ import annotations

import datetime as dt

import numpy as np

MINUTES_PER_HOUR = 60
MINUTES_PER_DAY = 1440
#: Length of one controller step [min].
STEP_MIN = 10
STEPS_PER_HOUR = MINUTES_PER_HOUR // STEP_MIN
STEPS_PER_DAY = MINUTES_PER_DAY // STEP_MIN
#: The year that yearly figures (consumption, capacity factor, penetration) refer to [d], [h].
DAYS_PER_YEAR = 365.0
HOURS_PER_YEAR = 24.0 * DAYS_PER_YEAR


def local_datetime(t: np.datetime64, utc_offset_min: int) -> dt.datetime:
    """``t`` (a naive numpy time in local standard time) as an aware datetime with that fixed offset.

    Parameters
    ----------
    t : the time, any numpy datetime64 unit (truncated to whole seconds).
    utc_offset_min : the local standard time's offset from UTC [min] (e.g. 60 for CET).
    """
    seconds = int(np.asarray(t).astype("datetime64[s]").astype(np.int64))
    naive = dt.datetime(1970, 1, 1) + dt.timedelta(seconds=seconds)
    return naive.replace(tzinfo=dt.timezone(dt.timedelta(minutes=utc_offset_min)))


def local_date(t: np.datetime64) -> dt.date:
    """The local date of ``t`` (a naive numpy time in local standard time, any unit)."""
    days = int(np.asarray(t).astype("datetime64[D]").astype(np.int64))
    return dt.date(1970, 1, 1) + dt.timedelta(days=days)
