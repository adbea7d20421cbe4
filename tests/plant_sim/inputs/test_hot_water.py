"""The seasonal hot-water demand: mains temperature correlation and the day factors."""

from __future__ import annotations

import numpy as np
import pytest

from plant_sim.devices.ewh import EwhParams
from plant_sim.inputs.hot_water import MainsClimate, mains_temperature_c, seasonal_demand_factors

YEAR_2015 = np.arange("2015-01-01", "2016-01-01", dtype="datetime64[D]")


def test_mains_temperature_follows_the_correlation_by_hand():
    """Burch & Christensen in degF for a 50 degF (10 degC) site with a 36 degF (20 K) monthly range:
    ratio 0.46, lag 29 days; the sine is at its bottom on day 15 + 29 and at its top half a period later."""
    climate = MainsClimate(t_air_mean_c=10.0, t_air_monthly_range_k=20.0)
    top_day = 15 + 29 + 180 / 0.986
    expected_f = 50 + 6 + 0.46 * 36 / 2
    assert mains_temperature_c(np.array([top_day]), climate)[0] == pytest.approx((expected_f - 32) * 5 / 9)
    low_day = 15 + 29
    expected_low_f = 50 + 6 - 0.46 * 36 / 2
    assert mains_temperature_c(np.array([low_day]), climate)[0] == pytest.approx(
        (expected_low_f - 32) * 5 / 9
    )


def test_mains_never_freezes():
    cold = MainsClimate(t_air_mean_c=-20.0, t_air_monthly_range_k=40.0)
    assert mains_temperature_c(np.arange(1, 366), cold).min() == 0.0


def test_seasonal_factors_keep_the_annual_mean_and_draw_more_in_winter():
    f = seasonal_demand_factors(YEAR_2015)
    assert f.shape == (365,)
    assert f.mean() == pytest.approx(1.0, abs=1e-12)
    feb, aug = f[31:59].mean(), f[212:243].mean()
    assert feb > 1.05 and aug < 0.95
    assert 30 <= int(np.argmax(f)) <= 60 and 200 <= int(np.argmin(f)) <= 245
    south = seasonal_demand_factors(YEAR_2015, MainsClimate(southern_hemisphere=True))
    assert south[212:243].mean() > 1.05  # the other hemisphere's winter


def test_seasonal_factors_of_a_leap_year_and_minute_times():
    days = np.arange("2016-01-01", "2017-01-01", dtype="datetime64[D]")
    f = seasonal_demand_factors(days.astype("datetime64[m]"))
    assert f.shape == (366,)
    assert f.mean() == pytest.approx(1.0, abs=2e-3)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"t_air_mean_c": 80.0}, "t_air_mean_c"), ({"t_air_monthly_range_k": -1.0}, "t_air_monthly_range_k"),
     ({"setpoint_c": 10.0}, "setpoint_c")],
)  # fmt: skip
def test_a_climate_out_of_range_is_refused_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        MainsClimate(**kwargs)


def test_an_unknown_season_is_refused():
    with pytest.raises(ValueError, match="hot_water_season"):
        EwhParams(hot_water_season="monsoon")
