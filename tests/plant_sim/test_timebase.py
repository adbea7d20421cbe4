"""plant_sim.timebase: the constants agree, local times and dates keep their wall clock and offset."""

import datetime as dt

import numpy as np
import pytest

from plant_sim.timebase import (
    DAYS_PER_YEAR,
    HOURS_PER_YEAR,
    MINUTES_PER_DAY,
    STEP_MIN,
    STEPS_PER_DAY,
    STEPS_PER_HOUR,
    local_date,
    local_datetime,
)


def test_constants_agree():
    assert STEPS_PER_DAY * STEP_MIN == MINUTES_PER_DAY and STEPS_PER_HOUR * STEP_MIN == 60
    assert HOURS_PER_YEAR == 8760.0 == 24 * DAYS_PER_YEAR


@pytest.mark.parametrize("unit", ["m", "s", "ns"])
def test_local_datetime_keeps_the_wall_clock_in_the_fixed_offset(unit):
    t = np.datetime64("2015-03-29T02:30", unit)  # a DST switch day: standard time has no gap
    got = local_datetime(t, 60)
    assert got == dt.datetime(2015, 3, 29, 2, 30, tzinfo=dt.timezone(dt.timedelta(hours=1)))
    assert got.astimezone(dt.UTC) == dt.datetime(2015, 3, 29, 1, 30, tzinfo=dt.UTC)


@pytest.mark.parametrize("unit", ["m", "D", "ns"])
def test_local_date_is_the_wall_clock_date(unit):
    assert local_date(np.datetime64("2015-12-31T23:59", unit)) == dt.date(2015, 12, 31)
    assert local_date(np.datetime64("1969-12-31T12:00", unit)) == dt.date(1969, 12, 31)
