"""SimBench's low-voltage grids with their own year: imported, solved against pandapower, written as
user files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import simbench as sb
from typer.testing import CliRunner

from plant_sim.grid.feeder_io import from_pandapower, read_network
from plant_sim.grid.powerflow import run_power_flow
from plant_sim.inputs.feeder_year import YEAR_DAYS, UserFiles, year_on_feeder
from plant_sim.inputs.simbench_case import SimbenchError, low_voltage_codes, write_simbench_case
from pvdr.cli import app
from tests.plant_sim.pandapower_reference import ideal_busbar, solve

CODES = [
    "1-LV-rural1--0-sw",
    "1-LV-rural2--0-sw",
    "1-LV-rural3--0-sw",
    "1-LV-semiurb4--0-sw",
    "1-LV-semiurb5--0-sw",
    "1-LV-urban6--0-sw",
]


def test_the_low_voltage_codes_are_the_six_grids():
    assert low_voltage_codes() == CODES


@pytest.mark.parametrize("code", CODES)
def test_power_flow_matches_pandapower_on_simbench_grids_with_their_profiles(code):
    """Each grid's own load and PV profiles at sampled quarter-hours (the year's highest PV among them):
    our AC power flow on the imported feeder against pandapower's Newton-Raphson on the SimBench net with
    its transformer replaced by the ideal busbar (the import's model), switches as they stand."""
    net = sb.get_simbench_net(code)
    f = from_pandapower(net)
    assert int(f.households.sum()) == len(net.load) and int(f.has_ewh.sum()) == len(set(net.load.bus))
    assert f.meta["transformer"]["sn_kva"] == pytest.approx(float(net.trafo.sn_mva.iloc[0]) * 1e3)
    prof = sb.get_absolute_values(net, profiles_instead_of_study_cases=True)
    p_load, q_load, p_sgen = prof[("load", "p_mw")], prof[("load", "q_mvar")], prof[("sgen", "p_mw")]
    steps = sorted({int(p_sgen.sum(axis=1).to_numpy().argmax()), 100, 17_000, 30_000})
    ref = ideal_busbar(net)
    col = {int(b): j for j, b in enumerate(f.load_bus_ids)}
    p_kw = np.zeros((len(steps), f.n_load_bus))
    q_kvar = np.zeros_like(p_kw)
    for k, t in enumerate(steps):
        for j, b in enumerate(net.load.loc[p_load.columns, "bus"]):
            p_kw[k, col[int(b)]] += p_load.iloc[t, j] * 1e3
            q_kvar[k, col[int(b)]] += q_load.iloc[t, j] * 1e3
        for j, b in enumerate(net.sgen.loc[p_sgen.columns, "bus"]):
            p_kw[k, col[int(b)]] -= p_sgen.iloc[t, j] * 1e3
    res = run_power_flow(f, p_kw, q_kvar, method="newton_raphson", v_dtype=np.float64)
    for k, t in enumerate(steps):
        ref.load["p_mw"] = p_load.iloc[t].to_numpy()
        ref.load["q_mvar"] = q_load.iloc[t].to_numpy()
        ref.sgen["p_mw"] = p_sgen.iloc[t].to_numpy()
        ref.sgen["q_mvar"] = 0.0
        v_ref, p_ref_kw = solve(ref, f.load_bus_ids)
        assert np.max(np.abs(res.v_pu[k] - v_ref)) <= 1e-6
        assert res.p_slack_kw[k] == pytest.approx(p_ref_kw, abs=1e-5)


@pytest.fixture(scope="module")
def rural1(tmp_path_factory):
    return write_simbench_case("1-LV-rural1--0-sw", tmp_path_factory.mktemp("simbench"))


def test_a_simbench_year_reads_back_as_the_grids_own_data(rural1):
    """The written files are a whole year of the grid's profiles: the reader keeps every bus's 15-minute
    energy, the PV per kWp is the generators' total over their rating, 29 February has the 28th's prices."""
    net = sb.get_simbench_net(rural1.code)
    feeder = read_network(rural1.network)
    year = year_on_feeder(
        feeder,
        files=UserFiles.of(rural1.load, rural1.pv, rural1.prices),
        pv_minute_model="wvm",
        min_days=YEAR_DAYS,
    )
    # the embedded prices' one missing day falls on 30/31 August (local standard time): two days dropped
    assert year.n_days == 364 and [str(d.date) for d in year.gap_report.dropped_days] == [
        "2016-08-30",
        "2016-08-31",
    ]
    assert year.day_start[0] == np.datetime64("2016-01-01T00:00")
    prof = sb.get_absolute_values(net, profiles_instead_of_study_cases=True)
    kept = np.repeat(np.isin(np.datetime64("2016-01-01") + np.arange(366), year.dates), 96)
    p_bus = np.zeros((kept.sum(), feeder.n_load_bus))
    col = {int(b): j for j, b in enumerate(feeder.load_bus_ids)}
    for j, b in enumerate(net.load.loc[prof[("load", "p_mw")].columns, "bus"]):
        p_bus[:, col[int(b)]] += prof[("load", "p_mw")].to_numpy()[kept, j] * 1e3
    np.testing.assert_allclose(
        year.p_load_kw.reshape(-1, 15, feeder.n_load_bus).mean(axis=1), p_bus, rtol=1e-9
    )
    pv = prof[("sgen", "p_mw")].to_numpy()[kept].sum(axis=1) / net.sgen.sn_mva.sum()
    np.testing.assert_allclose(year.pv_p_kw_per_kwp.reshape(-1, 15).mean(axis=1), pv, rtol=1e-9, atol=1e-12)
    h = year.hour_times.astype("datetime64[D]")
    feb29, feb28 = (
        year.price_eur_per_mwh[h == np.datetime64("2016-02-29")],
        year.price_eur_per_mwh[h == np.datetime64("2016-02-28")],
    )
    np.testing.assert_array_equal(feb29, feb28)
    assert feeder.name == rural1.code


def test_an_unknown_code_names_the_grids_there_are(tmp_path):
    with pytest.raises(SimbenchError, match=r"unknown SimBench code 'LV-nowhere'.*1-LV-rural1--0-sw"):
        write_simbench_case("LV-nowhere", tmp_path)
    res = CliRunner().invoke(app, ["hosting-capacity", "--simbench", "LV-nowhere", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "unknown SimBench code" in res.output


def test_hosting_capacity_of_a_simbench_grid_end_to_end(tmp_path):
    """With the grid's own year and an own hot-water shape beside it."""
    out = tmp_path / "hc"
    hot_water = tmp_path / "hot_water.csv"
    hot_water.write_text("hot_water_fraction\n" + "\n".join(["1"] * 12 + ["3"] * 12) + "\n")
    res = CliRunner().invoke(
        app,
        [
            "hosting-capacity",
            "--simbench",
            "1-LV-rural1--0-sw",
            "--hot-water",
            str(hot_water),
            "--smoke",
            "--engine",
            "serial",
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    r = json.loads((out / "results.json").read_text())
    assert r["inputs"]["households"] == 13 and r["inputs"]["days_kept"] == 364
    assert [d["date"] for d in r["inputs"]["days_dropped"]] == ["2016-08-30", "2016-08-31"]
    assert set(r["inputs"]["user_files"]) == {"load", "pv", "prices", "hot_water"}
    assert r["limits"]["p_max_kw"] == pytest.approx(160.0)
    assert all(v <= 0.0 for v in r["limits"]["p_min_head_kw"].values())
    report = (out / "report.md").read_text()
    assert "Table I per controller mode" in report
    # a strong rural net: the paper's mode's DR capacity exports far more than the 160 kVA transformer carries
    tb = r["transformer_backflow"]
    assert tb["sn_kva"] == pytest.approx(160.0)
    paper = tb["controller_modes"]["transformer"]
    assert paper["lowest_transformer_power_kw_at_dr"] < -160.0
    assert paper["largest_backflow_kw_at_dr_without_heaters"] >= -paper["lowest_transformer_power_kw_at_dr"]
    assert "exceeds the 160 kVA rating in reverse in transformer" in report
