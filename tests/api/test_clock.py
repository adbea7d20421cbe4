"""api.clock: a feeder's standard time has no DST, so every day has 144 steps."""

from __future__ import annotations

import datetime as dt

from api.clock import STEP, local_standard


def test_local_standard_time_keeps_the_winter_offset_in_summer():
    summer = dt.datetime(2026, 6, 1, 13, tzinfo=dt.UTC)
    local = local_standard(summer, "Europe/Zurich")
    assert local.isoformat() == "2026-06-01T14:00:00+01:00"
    assert local == summer
    winter = dt.datetime(2026, 1, 15, 13, tzinfo=dt.UTC)
    assert local_standard(winter, "Europe/Zurich").isoformat() == "2026-01-15T14:00:00+01:00"
    assert local_standard(summer, "America/New_York").isoformat() == "2026-06-01T08:00:00-05:00"


def test_a_standard_time_day_has_144_steps_across_a_dst_change():
    start = local_standard(dt.datetime(2026, 3, 28, 23, tzinfo=dt.UTC), "Europe/Zurich")  # 00:00 local
    end = local_standard(dt.datetime(2026, 3, 29, 23, tzinfo=dt.UTC), "Europe/Zurich")
    assert start.hour == end.hour == 0
    assert (end - start) / STEP == 144
