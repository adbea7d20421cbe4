"""PV scenarios and the upper bound around a forecast (``plant_sim.forecast.scenarios``)."""

from __future__ import annotations

import numpy as np
import pytest

from plant_sim.forecast.forecast import DEFAULT_FORECAST_PARAMS, ForecastParams, issue_draws, pv_forecast
from plant_sim.forecast.scenarios import pv_scenarios, pv_upper_bound


def clear_day_kw() -> np.ndarray:
    t = np.arange(1440)
    return 10.0 * np.clip(np.sin((t - 360) / 720 * np.pi), 0.0, None)


def test_seeded_reproducible_and_independent_of_the_forecast_draws() -> None:
    fc = pv_forecast(clear_day_kw(), 48, seed=3, day_index=5)
    a = pv_scenarios(fc, 48, 3, 5, 6, p_cap_kw=10.0)
    b = pv_scenarios(fc, 48, 3, 5, 6, p_cap_kw=10.0)
    assert a.shape == (6, 144 - 48) and np.array_equal(a, b)
    assert not np.array_equal(a, pv_scenarios(fc, 48, 4, 5, 6, p_cap_kw=10.0))
    # the forecast's own draws are untouched by drawing scenarios
    assert np.array_equal(issue_draws(3, 5, 48).z, issue_draws(3, 5, 48).z)
    assert np.array_equal(fc, pv_forecast(clear_day_kw(), 48, seed=3, day_index=5))


def test_scenarios_are_the_forecast_divided_by_a_model_factor() -> None:
    """At the issue step only the noise separates a scenario from the forecast; at full look-ahead the
    factor lies in the model's bounds; night stays zero; the cap holds."""
    params = ForecastParams(noise_sd=0.0)
    fc = pv_forecast(clear_day_kw(), 0, seed=1, day_index=0, params=params)
    sc = pv_scenarios(fc, 0, 1, 0, 40, params)
    assert np.allclose(sc[:, 0], fc[0])
    day = fc > 0.5
    ratio = fc[None, day] / sc[:, day]
    assert ratio.min() >= 1.0 - params.under_max - 1e-12 and ratio.max() <= 1.0 + params.over_max + 1e-12
    assert (sc[:, fc == 0] == 0).all()
    capped = pv_scenarios(fc, 0, 1, 0, 40, params, p_cap_kw=6.0)
    assert capped.max() <= 6.0


def test_a_scenarios_error_is_correlated_in_time_by_the_days_bias() -> None:
    """Within one scenario the ratio to the forecast keeps one sign of the bias over the afternoon."""
    fc = pv_forecast(clear_day_kw(), 0, seed=2, day_index=0)
    sc = pv_scenarios(fc, 0, 2, 0, 30)
    steps = slice(84, 96)  # 14:00-16:00, look-ahead 14-16 h: the bias dominates the spread
    ratio = sc[:, steps] / fc[None, steps]
    signs = np.sign(ratio - 1.0)
    assert (np.abs(signs.sum(axis=1)) >= 10).mean() > 0.8
    assert (signs.sum(axis=1) > 0).any() and (signs.sum(axis=1) < 0).any()  # both directions drawn


def test_the_upper_bound_covers_almost_every_scenario() -> None:
    fc = pv_forecast(clear_day_kw(), 30, seed=0, day_index=0)
    up = pv_upper_bound(fc, 30)
    sc = pv_scenarios(fc, 30, 0, 0, 50)
    assert (up >= fc - 1e-12).all()
    assert (sc > up + 1e-9).mean() < 0.01
    assert np.allclose(
        up[0], fc[0] / (1 - DEFAULT_FORECAST_PARAMS.n_sigma * DEFAULT_FORECAST_PARAMS.noise_sd)
    )


@pytest.mark.parametrize("bad", [0, -1, True, 2.5])
def test_bad_counts_and_lengths_are_errors(bad) -> None:
    fc = pv_forecast(clear_day_kw(), 0, seed=0)
    with pytest.raises(ValueError, match="n_scenarios"):
        pv_scenarios(fc, 0, 0, 0, bad)
    with pytest.raises(ValueError, match="steps"):
        pv_scenarios(fc[1:], 0, 0, 0, 3)
