"""The closed loop with the uncertainty-aware controller modes: what the plant sends and what it gets."""

from __future__ import annotations

import numpy as np
import pytest

from plant_sim.forecast.scenarios import pv_scenarios, pv_upper_bound

JUNE_DAY = 170
#: 2015-07-16, a clear day whose PV the heaters cannot absorb at 70 %.
SUNNY_JULY_DAY = 196


class _Recording:
    """A controller client that keeps every control request."""

    def __init__(self, client) -> None:
        self._client = client
        self.requests: list = []
        self.responses: list = []

    def control(self, feeder_id, req):
        self.requests.append(req)
        r = self._client.control(feeder_id, req)
        self.responses.append(r)
        return r

    def __getattr__(self, name):
        return getattr(self._client, name)


def _run(
    uncertainty: str,
    hours_days: int = 1,
    mode: str = "mpc",
    pv_shed_mode: str | None = None,
    day: int = JUNE_DAY,
):
    from api.inprocess import in_process_client
    from plant_sim.grid.feeder_io import load_reference_feeder
    from plant_sim.inputs.reference_data import load_reference_year
    from plant_sim.loop.closed_loop import ClosedLoop, Scenario
    from plant_sim.loop.summary import summarise

    year = load_reference_year()
    sc = Scenario(
        mode=mode, penetration=0.7, p_min_kw=-86.0, start_day=day, n_days=hours_days,
        feeder_id=f"unc-{uncertainty}-{mode}-{pv_shed_mode}", uncertainty=uncertainty, n_scenarios=4, seed=3,
        pv_shed_mode=pv_shed_mode,
    )  # fmt: skip
    feeder = load_reference_feeder()
    with in_process_client() as c:
        rec = _Recording(c)
        loop = ClosedLoop(year, feeder, sc, rec)
        res = loop.run()
    kwp = np.array([loop.config.kwp_per_bus[m].sum() for m in loop.pv_groups])
    return rec, summarise(res, feeder.has_ewh), kwp


@pytest.mark.parametrize("uncertainty", ["scenario", "chance", "robust"])
def test_each_mode_gets_its_spread_and_runs_a_day(uncertainty: str) -> None:
    rec, summ, kwp = _run(uncertainty, day=SUNNY_JULY_DAY)
    assert len(rec.requests) == 24
    req = rec.requests[8]
    assert req.uncertainty is not None and req.uncertainty.mode == uncertainty
    for fc in req.pv_forecasts:
        assert len(fc.p_scenarios_kw) == 4 and all(len(x) == len(fc.p_kw) for x in fc.p_scenarios_kw)
        assert all(u >= p - 1e-9 for u, p in zip(fc.p_upper_kw, fc.p_kw, strict=True))
    # the spread is the forecast's alone: the same as drawing it from the sent forecast
    p_kw = np.array([fc.p_kw for fc in req.pv_forecasts]).T
    got = np.array([fc.p_scenarios_kw for fc in req.pv_forecasts]).transpose(1, 2, 0)
    np.testing.assert_allclose(pv_scenarios(p_kw, 48, 3, SUNNY_JULY_DAY, 4, p_cap_kw=kwp), got, rtol=1e-12)
    upper = np.array([fc.p_upper_kw for fc in req.pv_forecasts]).T
    np.testing.assert_allclose(upper, pv_upper_bound(p_kw, 48, p_cap_kw=kwp), rtol=1e-12)
    routes = {r.diagnostics.route for r in rec.responses}
    assert not any(r.diagnostics.fallback_used for r in rec.responses)
    if uncertainty == "scenario":
        assert all(route.startswith("scenario/") for route in routes)
    assert summ["unmet_hot_water_kwh"] == 0.0
    assert summ["violation_minutes"] == 0
    _assert_shed_in_real_time(rec, summ)
    assert summ["energy_shed_realtime_kwh"] > 10.0  # the day's shed, all the guard's


def _assert_shed_in_real_time(rec: _Recording, summ: dict) -> None:
    """Every request asks for the real-time shed, no answer curtails, p_min holds (the guard's work)."""
    assert all(r.pv_shed_mode == "realtime" for r in rec.requests)
    for resp in rec.responses:
        for c in resp.commands.pv:
            assert all(x is None for x in c.setpoint_kw) and not any(c.off)
    assert summ["energy_shed_planned_kwh"] == 0.0
    assert summ["min_transformer_power_kw"] >= -86.0 - 0.05


def test_deterministic_mpc_sheds_in_real_time_when_asked() -> None:
    rec, summ, _ = _run("deterministic", pv_shed_mode="realtime", day=SUNNY_JULY_DAY)
    assert all(r.uncertainty is None for r in rec.requests)
    _assert_shed_in_real_time(rec, summ)
    assert max(max(p.shed_kw) for r in rec.responses for p in r.plan.pv) > 1.0  # the plan expects shed
    assert summ["energy_shed_realtime_kwh"] > 10.0  # which the guard does
    assert summ["unmet_hot_water_kwh"] == 0.0 and summ["violation_minutes"] == 0


def test_deterministic_requests_carry_no_spread_and_perfect_ignores_the_mode() -> None:
    rec, _, _ = _run("deterministic")
    assert all(r.uncertainty is None and r.pv_forecasts[0].p_scenarios_kw is None for r in rec.requests)
    rec, _, _ = _run("robust", mode="perfect")
    assert len(rec.requests) == 1 and rec.requests[0].uncertainty is None


def test_bad_scenario_settings_are_refused() -> None:
    from plant_sim.loop.closed_loop import Scenario

    with pytest.raises(ValueError, match="uncertainty"):
        Scenario(uncertainty="fuzzy")
    with pytest.raises(ValueError, match="n_scenarios"):
        Scenario(n_scenarios=0)
    with pytest.raises(ValueError, match="chance_level"):
        Scenario(chance_level=0.2)
    with pytest.raises(ValueError, match="pv_shed_mode"):
        Scenario(pv_shed_mode="later")
    with pytest.raises(ValueError, match="pv_shed_mode realtime needs the guard"):
        Scenario(pv_shed_mode="realtime", guard=False)


def test_the_uncertainty_aware_modes_shed_in_real_time_by_default() -> None:
    from plant_sim.loop.closed_loop import Scenario

    for unc in ("scenario", "chance", "robust"):
        assert Scenario(mode="mpc", uncertainty=unc).pv_shed_mode == "realtime"
        assert Scenario(mode="day_ahead", uncertainty=unc).pv_shed_mode == "realtime"
        assert Scenario(mode="mpc", uncertainty=unc, guard=False).pv_shed_mode == "planned"  # nobody to shed
        assert Scenario(mode="perfect", uncertainty=unc).pv_shed_mode == "planned"  # the reference ignores it
    assert Scenario(mode="mpc").pv_shed_mode == "planned"  # the paper's
    assert Scenario(mode="mpc", uncertainty="scenario", pv_shed_mode="planned").pv_shed_mode == "planned"


def test_forecast_modes_learn_the_demand_by_default_and_the_references_know_it() -> None:
    from plant_sim.loop.closed_loop import Scenario

    assert Scenario(mode="mpc").draw_forecast == "learned"
    assert Scenario(mode="day_ahead").draw_forecast == "learned"
    assert Scenario(mode="perfect").draw_forecast == "oracle"
    assert Scenario(mode="no_dr").draw_forecast == "oracle"
    assert Scenario(mode="mpc", draw_forecast="oracle").draw_forecast == "oracle"  # the labelled option


def test_simulate_refuses_a_real_time_shed_without_the_guard():
    from typer.testing import CliRunner

    from pvdr.cli import app

    res = CliRunner().invoke(app, ["simulate", "--pv-shed-mode", "realtime", "--no-guard", "--days", "1"])
    assert res.exit_code == 2
    assert "pv_shed_mode realtime needs the guard" in res.output and "Traceback" not in res.output
