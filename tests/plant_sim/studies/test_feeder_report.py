"""The feeder report on a short slice of the embedded year (the whole year runs in ``make demo``)."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from api.inprocess import direct_client
from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.inputs.reference_data import load_reference_year, select_days
from plant_sim.loop.no_dr_schedule import no_dr_schedule
from plant_sim.studies.feeder_report import build_feeder_report
from pvdr.cli import app


@pytest.fixture(scope="module")
def june():
    year = load_reference_year(seed=0)
    return select_days(year, 160, 7)  # a week in June: strong PV, backflow at high penetration


@pytest.fixture(scope="module")
def ewh_kw(june):
    with direct_client() as client:
        return no_dr_schedule(june, load_reference_feeder(), client).ewh_p_kw


@pytest.fixture(scope="module")
def report(june, ewh_kw):
    other = {"point_sensor": select_days(load_reference_year(seed=0, pv_minute_model="point_sensor"), 160, 7)}
    return build_feeder_report(
        june, load_reference_feeder(), ewh_kw, p_min_penetrations=(0.6, 1.0), other_years=other
    )


def test_calibration_figures(report, june):
    # DACHCZ is a property of the feeder alone: calibrated to 8.65 kWp per bus (the paper's stated input)
    assert report.dachcz_kwp_per_bus == pytest.approx(8.65, abs=0.01)
    assert report.dachcz_kwp_per_household == pytest.approx(0.865, abs=0.01)
    assert report.hot_water_kwh_per_household_day == pytest.approx(1.03)
    # the week's own capacity factor, not the year's
    assert report.pv_capacity_factor == pytest.approx(float(june.pv_p_kw_per_kwp.mean()))
    assert report.n_days == 7
    assert report.peak_load_kw == pytest.approx(float(june.p_load_kw.sum(axis=1).max()))
    assert report.design_peak_kw == pytest.approx(report.peak_load_kw + 20 * 4.5)
    assert report.min_voltage_pu_at_p_max >= 0.96  # the paper: the 220 kVA peak keeps every node >= 0.96


def test_p_min_is_backed_by_the_power_flow(report, june, ewh_kw):
    feeder = load_reference_feeder()
    assert -250 < report.p_min_kw < 0
    assert report.p_min_violating_minutes > 0
    assert report.pv_minute_model == "wvm" and report.p_min_quantile == 0.0
    assert set(report.p_min_kw_by_pv_minute_model) == {"wvm", "point_sensor"}
    assert report.p_min_kw_by_pv_minute_model["wvm"] == report.p_min_kw
    # Re-run one penetration: no minute above p_min violates the 3 % rise.
    cons = report.consumption_kwh_per_household_year
    kwp_bus = 1.0 * cons / (8760 * report.pv_capacity_factor) * feeder.households
    p = june.p_load_kw + ewh_kw - june.pv_bus_p_kw_per_kwp * kwp_bus[None, :]
    res = PowerFlowEngine(feeder).run(p, june.q_load_kvar, keep_v=False)
    above = res.p_slack_kw > report.p_min_kw
    assert np.all(res.max_rise_pu[above] <= 0.03 + 1e-12)
    assert np.any(res.max_rise_pu > 0.03)


def test_a_quantile_gives_a_less_conservative_limit(june, ewh_kw):
    feeder = load_reference_feeder()
    safe = build_feeder_report(june, feeder, ewh_kw, p_min_penetrations=(0.6, 1.0))
    lax = build_feeder_report(june, feeder, ewh_kw, p_min_penetrations=(0.6, 1.0), p_min_quantile=0.05)
    assert lax.p_min_kw < safe.p_min_kw  # more negative: 5 % of the violating minutes lie above it


def test_losses_and_voltages_are_physical(report):
    assert 0.1 < report.losses_pct_at_zero_pv < 5.0
    assert 0.9 < report.min_voltage_pu_year_no_pv <= report.min_voltage_pu_at_peak <= 1.01


def test_no_dr_schedule_delivers_all_hot_water(ewh_kw):
    # a week of draws is 7 x 10.3 kWh per heater; the heaters refill it (+- the initial SoC offset)
    e_kwh = ewh_kw.sum(axis=0) / 60.0
    assert np.all(np.abs(e_kwh - 7 * 10.3) < 10.3)


def test_cli_json_and_errors(tmp_path):
    runner = CliRunner()
    bad = tmp_path / "feeder.json"
    bad.write_text(json.dumps({"format": "pvdr-feeder", "version": 1, "buses": []}))
    res = runner.invoke(app, ["feeder-report", "--json", "--feeder", str(bad)])
    assert res.exit_code == 2
    assert "error:" in res.output
    res = runner.invoke(app, ["feeder-report", "--load", str(bad)])
    assert res.exit_code == 2
    assert "go together" in res.output


def test_feeder_head_limits_are_backed_by_the_power_flow(report, june, ewh_kw):
    """Each head's limit: no minute whose power into that feeder stays above it has a rise over 3 % on
    that feeder's buses; together the heads allow more backflow than the single transformer limit."""
    from plant_sim.grid.network_model import network_from_feeder

    feeder = load_reference_feeder()
    network = network_from_feeder(feeder)
    of = network.feeder_of_bus[network.bus_ids != network.slack_bus]
    assert set(report.p_min_head_kw) == {str(int(b)) for b in network.head_bus_ids}
    cons = report.consumption_kwh_per_household_year
    kwp_bus = 1.0 * cons / (8760 * report.pv_capacity_factor) * feeder.households
    p = june.p_load_kw + ewh_kw - june.pv_bus_p_kw_per_kwp * kwp_bus[None, :]
    res = PowerFlowEngine(feeder).run(p, june.q_load_kvar, keep_v=True, v_dtype=np.float64)
    for f, head in enumerate(network.head_bus_ids):
        limit = report.p_min_head_kw[str(int(head))]
        assert -250 < limit < 0
        cols = of == f
        above = p[:, cols].sum(axis=1) > limit
        assert np.all(res.v_pu[above][:, cols].max(axis=1) - res.v_slack_pu <= 0.03 + 1e-12)
    assert sum(report.p_min_head_kw.values()) < report.p_min_kw
