"""``pvdr hosting-capacity`` on a net nobody here wrote (Kerber Landnetz), and its pieces against
independent references."""

from __future__ import annotations

import json
import re

import numpy as np
import pandapower as pp
import pandapower.networks as pn
import pytest
from typer.testing import CliRunner

from plant_sim.grid.feeder_io import from_pandapower, load_reference_feeder
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.studies.dachcz import dachcz_hosting_capacity
from plant_sim.studies.hosting_capacity import nodal_hosting_capacity_kwp, rise_by_bus
from pvdr.cli import app


@pytest.fixture(scope="module")
def landnetz_json(tmp_path_factory):
    path = tmp_path_factory.mktemp("net") / "landnetz.json"
    pp.to_json(pn.create_kerber_landnetz_kabel_1(), str(path))
    return path


def test_nodal_capacity_is_where_the_bus_alone_reaches_three_percent():
    feeder = load_reference_feeder()
    kwp = nodal_hosting_capacity_kwp(feeder)
    engine = PowerFlowEngine(feeder)
    far = int(np.argmax(feeder.path_length_km()))
    near = int(np.argmin(feeder.path_length_km()))
    assert kwp[far] < kwp[near]  # the end of a feeder takes least
    for b, scale, ok in ((far, 0.999, True), (far, 1.001, False), (near, 0.999, True)):
        p = np.zeros((1, feeder.n_load_bus))
        p[0, b] = -kwp[b] * scale
        v = engine.run(p, np.zeros_like(p), keep_v=True).v_pu
        assert (float(np.max(v)) - feeder.v_slack_pu <= 0.03) == ok


def test_rise_by_bus_reaches_three_percent_at_the_dachcz_capacity():
    feeder = load_reference_feeder()
    d = dachcz_hosting_capacity(feeder)
    rise = rise_by_bus(feeder, [0.0, d.kwp_per_household])
    assert np.all(np.abs(rise[0]) <= 1e-6)  # the cables' capacitive rise alone
    assert rise[1].max() == pytest.approx(0.03, abs=1e-6)


def test_hosting_capacity_of_a_kerber_net_end_to_end(landnetz_json, tmp_path):
    out = tmp_path / "hc"
    res = CliRunner().invoke(
        app,
        [
            "hosting-capacity",
            "--feeder",
            str(landnetz_json),
            "--smoke",
            "--engine",
            "serial",
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    r = json.loads((out / "results.json").read_text())
    assert set(r["controller_modes"]) == {"transformer", "feeder_heads", "voltage"}
    for e in r["controller_modes"].values():
        hc = e["hosting_capacity_pct"]
        assert set(hc) >= {"dachcz", "load_correlation", "dr", "dr_voltage_only", "dr_without_curtailment"}
        assert hc["dr_without_curtailment"] <= hc["dr_voltage_only"] + 1e-9
    # the feeder is the net's, not the reference: 8 households, its 100 kVA transformer, 2 feeder heads
    assert r["inputs"]["households"] == 8 and r["inputs"]["feeder_heads"] == 2
    assert r["limits"]["p_max_kw"] == pytest.approx(100.0)
    assert len(r["limits"]["p_min_head_kw"]) == 2
    dachcz = r["controller_modes"]["transformer"]["hosting_capacity_pct"]["dachcz"]
    feeder = from_pandapower(pn.create_kerber_landnetz_kabel_1())
    assert dachcz > 100.0  # a strong rural cable net: the searches scale with it
    assert len(r["nodal_hosting_capacity_kwp"]) == feeder.n_load_bus
    # the registration body is what the service takes
    from api.inprocess import direct_client
    from api.schemas import FeederCreate

    body = json.loads((out / r["registration_file"]).read_text())
    reg = FeederCreate.model_validate(body)
    assert reg.controller_mode == r["best_controller_mode"]
    with direct_client() as client:
        assert client.register_or_update_feeder(reg).feeder_id == reg.feeder_id
    report = (out / "report.md").read_text()
    assert "Table I per controller mode" in report and "rise_by_bus.png" in report
    assert (out / "rise_by_bus.png").stat().st_size > 0


def test_bad_networks_exit_2_naming_the_file_and_element(tmp_path):
    missing = CliRunner().invoke(app, ["hosting-capacity", "--feeder", str(tmp_path / "nope.json")])
    assert missing.exit_code == 2 and "nope.json: no such file" in missing.output
    net = pn.create_kerber_landnetz_kabel_1()
    b = net.load.bus.to_numpy()
    pp.create_line(net, int(b[0]), int(b[-1]), 0.1, "NAYY 4x50 SE")
    meshed = tmp_path / "meshed.json"
    pp.to_json(net, str(meshed))
    res = CliRunner().invoke(app, ["hosting-capacity", "--feeder", str(meshed)])
    assert res.exit_code == 2 and "closes a loop" in res.output
    other = tmp_path / "other.json"
    other.write_text('{"hello": 1}')
    res = CliRunner().invoke(app, ["hosting-capacity", "--feeder", str(other)])
    assert res.exit_code == 2 and "neither a pvdr-feeder file nor a pandapower net" in res.output


@pytest.mark.parametrize("name", ["landnetz, PV at the far end", "Ortsnetz Süd (2024)", "...", "a" * 80])
def test_feeder_ids_from_any_name_are_accepted_by_the_service(name):
    from api.schemas import FeederCreate
    from plant_sim.studies.hosting_capacity import feeder_id_of

    ident = feeder_id_of(name)
    field = FeederCreate.model_fields["feeder_id"]
    pattern = next(m.pattern for m in field.metadata if hasattr(m, "pattern"))
    assert re.fullmatch(pattern, ident), ident


def test_a_bad_import_limit_exits_2_naming_it(landnetz_json, tmp_path):
    res = CliRunner().invoke(
        app, ["hosting-capacity", "--feeder", str(landnetz_json), "--p-max-kw", "-5", "--out", str(tmp_path)]
    )
    assert res.exit_code == 2 and "p_max_kw must be > 0" in res.output
    assert not (tmp_path / "results.json").exists()


def test_the_largest_backflow_bounds_the_transformer_power_of_the_power_flow():
    """Without heaters the transformer carries at most the buses' export (losses only reduce it), and the
    two agree to the losses in the minute of the largest export."""
    from plant_sim.inputs.feeder_year import year_on_feeder
    from plant_sim.inputs.reference_data import select_days
    from plant_sim.studies.hosting_capacity import largest_backflow_kw

    feeder = from_pandapower(pn.create_kerber_landnetz_kabel_1())
    year = year_on_feeder(feeder, pv_minute_model="interpolated")
    d0 = int(np.flatnonzero(year.dates == np.datetime64("2015-06-20"))[0])
    days = select_days(year, d0, 2)
    kwp_hh = 6.0
    export = largest_backflow_kw(days, feeder, kwp_hh)
    kwp_bus = feeder.pv_kwp_per_bus(kwp_hh)
    p = days.p_load_kw - days.pv_bus_p_kw_per_kwp * kwp_bus[None, :]
    res = PowerFlowEngine(feeder).run(p, days.q_load_kvar - days.pv_bus_q_kvar_per_kwp * kwp_bus[None, :])
    assert export > 0.0
    assert -res.p_slack_kw.min() <= export + 1e-9
    assert -res.p_slack_kw.min() == pytest.approx(export, rel=0.05)


def test_the_registration_carries_the_groups_and_heater_size_of_the_study():
    from api.inprocess import direct_client
    from plant_sim.inputs.feeder_year import year_on_feeder
    from plant_sim.studies.hosting_capacity import registration

    feeder = from_pandapower(pn.create_kerber_landnetz_kabel_1())
    year = year_on_feeder(feeder, pv_minute_model="interpolated")
    limits = {"p_min_kw": -80.0, "p_max_kw": 100.0}
    body = registration(
        year, feeder, "transformer", 1.0, limits, direct_client,
        {"n_ewh_groups": 2, "c_sw_eur": 0.1, "ewh_p_rated_kw": 3.0, "ewh_storage_h": 48.0},
    )  # fmt: skip
    assert len(body["ewh_groups"]) == 2 and body["c_sw_eur"] == pytest.approx(0.1)
    members = sum(len(g["members"]) for g in body["ewh_groups"])
    assert members == int(feeder.has_ewh.sum())
    assert [g["p_rated_kw"] for g in body["ewh_groups"]] == [
        3.0 * len(g["members"]) for g in body["ewh_groups"]
    ]
    # a one-household heater with 48 h of its 1.03 kWh a day
    per_heater = [g["soc_max_kwh"] / len(g["members"]) for g in body["ewh_groups"]]
    assert per_heater == pytest.approx([2.06, 2.06])


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [("--ewh-groups", "0", "--ewh-groups: must be >= 1"), ("--ewh-kw", "-1", "--ewh-kw: must be > 0"),
     ("--c-sw", "-0.5", "--c-sw: must be >= 0")],
)  # fmt: skip
def test_bad_closed_loop_options_exit_2_naming_them(landnetz_json, tmp_path, option, value, message):
    res = CliRunner().invoke(
        app, ["hosting-capacity", "--feeder", str(landnetz_json), option, value, "--out", str(tmp_path)]
    )
    assert res.exit_code == 2 and message in res.output
