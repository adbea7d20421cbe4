"""What PV the plant asks the controller to plan against (``Scenario.plan_pv``): mean, peak, margin."""

from __future__ import annotations

import numpy as np
import pytest

from api.inprocess import in_process_client
from plant_sim.forecast.forecast import pv_perfect_forecast, pv_perfect_peak, step_maxima, step_means
from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.inputs.pv_minute import spike_margin_kw_per_kwp
from plant_sim.inputs.reference_data import load_reference_year
from plant_sim.loop.closed_loop import ClosedLoop, Scenario
from plant_sim.loop.invariants import invariants_report
from plant_sim.timebase import MINUTES_PER_DAY

SUMMER_DAY = 170


@pytest.fixture(scope="module")
def year():
    return load_reference_year(seed=0)


@pytest.fixture(scope="module")
def feeder():
    return load_reference_feeder()


def loop(year, feeder, **kw: object) -> ClosedLoop:
    sc = Scenario(**({"penetration": 0.7, "start_day": SUMMER_DAY, "n_days": 1} | kw))  # type: ignore[arg-type]
    return ClosedLoop(year, feeder, sc, client=None)  # type: ignore[arg-type]


def test_spike_margin_on_a_synthetic_series():
    night = np.zeros(10)
    spiky = np.array([1.0] * 9 + [2.0])  # mean 1.1, max 2: spike 0.9
    flat = np.full(10, 0.5)  # spike 0
    x = np.concatenate([night, spiky, flat, night])
    assert spike_margin_kw_per_kwp(x, 1.0) == pytest.approx(0.9)
    assert spike_margin_kw_per_kwp(x, 0.0) == 0.0
    assert spike_margin_kw_per_kwp(x, 0.5) == pytest.approx(0.45)  # the night steps do not count
    assert spike_margin_kw_per_kwp(np.stack([x, 2 * x], axis=1), 1.0) == pytest.approx(1.8)
    assert spike_margin_kw_per_kwp(np.zeros(20)) == 0.0
    with pytest.raises(ValueError, match="multiple of 10"):
        spike_margin_kw_per_kwp(np.zeros(15))


def test_step_maxima_and_the_perfect_peak():
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.1, 1.0, (MINUTES_PER_DAY, 3))
    mx = step_maxima(x)
    assert mx.shape == (144, 3)
    np.testing.assert_array_equal(mx[5], x[50:60].max(axis=0))
    peak, mean = pv_perfect_peak(x, 48), pv_perfect_forecast(x, 48)
    assert peak.shape == mean.shape == (96, 3)
    assert np.all(peak >= mean) and np.all(mean == np.maximum(step_means(x), 0.0)[48:])


def test_peak_sends_the_minute_maximum_of_each_step(year, feeder):
    lp = loop(year, feeder, mode="perfect", plan_pv="peak")
    assert lp.feeder_config().pv_spike_margin_kw_per_kwp == 0.0
    req = lp._request(SUMMER_DAY, 8, lp.soc0, 0.0)
    sl = slice(SUMMER_DAY * MINUTES_PER_DAY, (SUMMER_DAY + 1) * MINUTES_PER_DAY)
    bus = np.asarray(year.pv_bus_p_kw_per_kwp)[sl]
    for s, members in enumerate(lp.pv_groups):
        fc = req.pv_forecasts[s]
        assert fc.group_id == f"pv-{s + 1}"
        group_kw = bus[:, members] @ lp.config.kwp_per_bus[members]  # (1440,) [kW]
        minute_max = np.maximum(group_kw.reshape(144, 10).max(axis=1), 0.0)[48:]
        np.testing.assert_allclose(fc.p_peak_kw, minute_max, rtol=0, atol=1e-9)
        assert np.all(np.asarray(fc.p_peak_kw) >= np.asarray(fc.p_kw))
    assert any(np.max(np.asarray(f.p_peak_kw) - np.asarray(f.p_kw)) > 0.01 for f in req.pv_forecasts)


def test_mean_is_the_default_and_sends_no_peak(year, feeder):
    lp = loop(year, feeder, mode="perfect")
    assert lp.sc.plan_pv == "mean"
    assert lp.feeder_config().pv_spike_margin_kw_per_kwp == 0.0
    assert all(f.p_peak_kw is None for f in lp._request(SUMMER_DAY, 8, lp.soc0, 0.0).pv_forecasts)


@pytest.mark.parametrize(("mode", "plan_pv"), [("perfect", "margin"), ("mpc", "peak"), ("mpc", "margin")])
def test_margin_is_registered_from_the_data(year, feeder, mode, plan_pv):
    lp = loop(year, feeder, mode=mode, plan_pv=plan_pv)
    derived = spike_margin_kw_per_kwp(np.asarray(year.pv_bus_p_kw_per_kwp))
    assert lp.feeder_config().pv_spike_margin_kw_per_kwp == pytest.approx(derived)
    assert 0.0 < derived < 1.0
    assert all(f.p_peak_kw is None for f in lp._request(SUMMER_DAY, 8, lp.soc0, 0.0).pv_forecasts)
    given = loop(year, feeder, mode=mode, plan_pv=plan_pv, pv_spike_margin_kw_per_kwp=0.1)
    assert given.feeder_config().pv_spike_margin_kw_per_kwp == 0.1


def test_bad_plan_pv_is_refused():
    with pytest.raises(ValueError, match="plan_pv"):
        Scenario(plan_pv="max")
    with pytest.raises(ValueError, match="pv_spike_margin_kw_per_kwp"):
        Scenario(plan_pv="margin", pv_spike_margin_kw_per_kwp=-0.1)


@pytest.mark.slow
@pytest.mark.parametrize("plan_pv", ["peak", "margin"])
def test_a_day_planned_on_the_peak_keeps_the_invariants(year, feeder, plan_pv):
    sc = Scenario(
        mode="perfect", penetration=0.7, p_min_kw=-140.0, start_day=SUMMER_DAY, n_days=1, plan_pv=plan_pv
    )
    with in_process_client() as c:
        res = ClosedLoop(year, feeder, sc, c).run()
    assert invariants_report(res, feeder.has_ewh)["all_hold"]
