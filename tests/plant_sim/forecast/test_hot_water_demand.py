"""The learned daily hot-water demand: the forecast itself, and what the closed loop tells the controller."""

from __future__ import annotations

import numpy as np
import pytest

from plant_sim.forecast.hot_water_demand import WINDOW_DAYS, delivered_kwh, learned_daily_kwh

WINTER_DAY = 40  # mid-February on the embedded year: the seasonal factor is near its top


def test_without_history_the_registered_mean_is_the_forecast():
    mean = np.array([10.3, 0.0, 5.0])
    np.testing.assert_array_equal(learned_daily_kwh(np.zeros((0, 3)), mean), mean)


def test_the_forecast_is_the_mean_of_the_last_window_days():
    history = np.arange(30.0).reshape(10, 3)  # day k of heater j: 3k + j
    got = learned_daily_kwh(history, np.zeros(3))
    np.testing.assert_allclose(got, history[-WINDOW_DAYS:].mean(axis=0))
    np.testing.assert_allclose(learned_daily_kwh(history[:2], np.zeros(3)), history[:2].mean(axis=0))
    assert (learned_daily_kwh(-np.ones((2, 3)), np.zeros(3)) == 0).all()  # never below zero


def test_bad_history_is_refused():
    with pytest.raises(ValueError, match="history_kwh"):
        learned_daily_kwh(np.ones((2, 4)), np.zeros(3))
    with pytest.raises(ValueError, match="window_days"):
        learned_daily_kwh(np.ones((2, 3)), np.zeros(3), window_days=0)


def test_delivered_is_heating_minus_the_tanks_gain():
    np.testing.assert_allclose(delivered_kwh([12.0, 3.0], [5.0, 2.0], [7.0, 1.0]), [10.0, 4.0])


class _Recording:
    """A controller client that keeps every control request it forwards."""

    def __init__(self, client):
        self._client, self.requests = client, []

    def control(self, feeder_id, req):
        self.requests.append(req)
        return self._client.control(feeder_id, req)

    def __getattr__(self, name):
        return getattr(self._client, name)


def _told_daily_kwh(season: str, forecast: str):
    """Each day's draw energy told to the controller (over all groups), the true one per day, the registered
    mean and the run."""
    from api.inprocess import in_process_client
    from plant_sim.devices.ewh import EwhParams
    from plant_sim.grid.feeder_io import load_reference_feeder
    from plant_sim.inputs.hot_water import seasonal_demand_factors
    from plant_sim.inputs.reference_data import load_reference_year
    from plant_sim.loop.closed_loop import ClosedLoop, Scenario

    year = load_reference_year()
    sc = Scenario(
        mode="perfect", penetration=0.3, start_day=WINTER_DAY, n_days=3, feeder_id=f"learn-{forecast}",
        ewh=EwhParams(hot_water_season=season), draw_forecast=forecast,
    )  # fmt: skip
    with in_process_client() as c:
        rec = _Recording(c)
        loop = ClosedLoop(year, load_reference_feeder(), sc, rec)
        res = loop.run()
    told = [sum(sum(g.draw_kwh) for g in r.ewh_draw_forecasts) for r in rec.requests]
    factor = seasonal_demand_factors(year.day_start)[WINTER_DAY : WINTER_DAY + 3]
    truth = (factor if season == "seasonal" else np.ones(3)) * loop.demand_kwh_day.sum()
    return told, truth, float(loop.demand_kwh_day.sum()), res


def test_learned_draws_come_from_the_metered_days_before():
    """Day one is told the registered mean, each later day the delivered energy of the days before it (the
    true draws, as no hot water goes unmet); the plant draws the true ones throughout."""
    told, truth, mean, res = _told_daily_kwh("seasonal", "learned")
    assert len(told) == 3  # perfect mode asks once a day
    assert told[0] == pytest.approx(mean, rel=1e-12)  # no history yet
    assert truth[0] > 1.05 * mean  # a winter day draws more than the mean
    assert told[1] == pytest.approx(truth[0], rel=1e-9)
    assert told[2] == pytest.approx(truth[:2].mean(), rel=1e-9)
    assert res.plant.unmet_hot_water_kwh.sum() == 0.0
    oracle, truth_o, _, _ = _told_daily_kwh("seasonal", "oracle")
    np.testing.assert_allclose(oracle, truth_o, rtol=1e-9)
