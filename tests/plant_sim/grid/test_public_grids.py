"""Networks nobody here wrote: the Kerber grids of ``pandapower.networks`` imported, solved and simulated."""

from __future__ import annotations

import copy
import json

import numpy as np
import pandapower as pp
import pandapower.networks as pn
import pytest

from plant_sim.errors import FeederValidationError
from plant_sim.grid.feeder_io import feeder_from_dict, feeder_to_dict, from_pandapower
from plant_sim.grid.powerflow import run_power_flow
from tests.plant_sim.pandapower_reference import ideal_busbar, solve

KERBER = {
    "landnetz_kabel_1": pn.create_kerber_landnetz_kabel_1,
    "dorfnetz": pn.create_kerber_dorfnetz,
    "vorstadtnetz_kabel_1": pn.create_kerber_vorstadtnetz_kabel_1,
}


@pytest.mark.parametrize("name", sorted(KERBER))
def test_kerber_nets_are_cut_at_their_transformer(name):
    net = KERBER[name]()
    f = from_pandapower(net)
    tr = net.trafo.iloc[0]
    assert f.slack_bus == int(tr["lv_bus"])
    assert f.v_slack_pu == pytest.approx(float(net.ext_grid["vm_pu"].iloc[0]))
    assert int(tr["hv_bus"]) not in set(f.bus["id"].tolist())
    assert f.meta["transformer"]["sn_kva"] == pytest.approx(float(tr["sn_mva"]) * 1e3)
    # one household (and one heater) per load element, the PV spread over the households
    assert int(f.households.sum()) == len(net.load)
    assert np.array_equal(f.has_ewh, f.households > 0)
    assert f.pv_share.sum() == pytest.approx(1.0)
    assert np.allclose(f.pv_share[f.households > 0], f.households[f.households > 0] / len(net.load))
    # every LV line kept with its whole-line impedance
    assert len(f.line) == len(net.line)
    ln = net.line.iloc[0]
    k = int(np.flatnonzero(f.line["id"] == net.line.index[0])[0])
    assert f.line["r_ohm"][k] == pytest.approx(ln["r_ohm_per_km"] * ln["length_km"] / ln["parallel"])
    assert len(np.unique(f.feeder_index())) == len(net.line[net.line["from_bus"] == tr["lv_bus"]])


def test_a_feeder_file_of_an_imported_net_reads_back():
    """pandapower's std_type names are not in the cable catalogue: they label lines whose values are given."""
    f = from_pandapower(pn.create_kerber_dorfnetz())
    g = feeder_from_dict(json.loads(json.dumps(feeder_to_dict(f))))
    assert np.array_equal(g.bus, f.bus)
    assert np.allclose(g.line["r_ohm"], f.line["r_ohm"])
    assert set(g.line["cable_type"]) == set(f.line["cable_type"])
    data = feeder_to_dict(f)
    data["lines"][0].pop("i_max_a")
    with pytest.raises(FeederValidationError, match="unknown cable type"):
        feeder_from_dict(data)


def _net_with_loads():
    net = pn.create_kerber_landnetz_kabel_1()
    assert len(net.trafo) == 1
    return net


def test_unsupported_topologies_are_refused_naming_the_element():
    net = _net_with_loads()
    two = copy.deepcopy(net)
    pp.create_transformer(
        two, int(net.trafo.hv_bus.iloc[0]), int(net.trafo.lv_bus.iloc[0]), "0.25 MVA 20/0.4 kV"
    )
    with pytest.raises(FeederValidationError, match=r"trafo: one MV/LV transformer supported, got 2"):
        from_pandapower(two)
    lv_slack = copy.deepcopy(net)
    lv_slack.ext_grid.loc[lv_slack.ext_grid.index[0], "bus"] = int(net.trafo.lv_bus.iloc[0])
    with pytest.raises(FeederValidationError, match=r"trafo: the ext_grid must feed the transformer's"):
        from_pandapower(lv_slack)
    meshed = copy.deepcopy(net)
    b = meshed.load.bus.to_numpy()
    pp.create_line(meshed, int(b[0]), int(b[-1]), 0.1, "NAYY 4x50 SE")
    with pytest.raises(FeederValidationError, match="closes a loop"):
        from_pandapower(meshed)
    cut = copy.deepcopy(net)
    cut.line.loc[cut.line.index[0], "in_service"] = False
    with pytest.raises(FeederValidationError, match="not connected to the slack bus"):
        from_pandapower(cut)


@pytest.mark.parametrize("name", ["landnetz_kabel_1", "vorstadtnetz_kabel_1"])
def test_power_flow_matches_pandapower_on_kerber_nets(name):
    """Our AC power flow on the imported net against pandapower's Newton-Raphson on the original net with
    its transformer replaced by the ideal busbar (the import's model), on sampled random minutes."""
    net = KERBER[name]()
    f = from_pandapower(net)
    ref = ideal_busbar(net)
    ref.load.drop(ref.load.index, inplace=True)
    for b in f.load_bus_ids:
        pp.create_load(ref, int(b), p_mw=0.0, q_mvar=0.0)
    rng = np.random.default_rng(3)
    n_t = 5
    hh = f.households.astype(float)
    # household load 0.2-4 kW each, PV 0-12 kW per household (reverse flow in some minutes)
    p_kw = hh * rng.uniform(0.2, 4.0, (n_t, f.n_load_bus)) - hh * rng.uniform(0.0, 12.0, (n_t, f.n_load_bus))
    q_kvar = 0.25 * hh * rng.uniform(0.0, 1.0, (n_t, f.n_load_bus))
    res = run_power_flow(f, p_kw, q_kvar, method="newton_raphson", v_dtype=np.float64)
    bus_pos = {int(b): k for k, b in enumerate(f.load_bus_ids)}
    order = [bus_pos[int(b)] for b in ref.load.bus]
    for t in range(n_t):
        ref.load["p_mw"] = p_kw[t, order] / 1e3
        ref.load["q_mvar"] = q_kvar[t, order] / 1e3
        v_ref, p_ref_kw = solve(ref, f.load_bus_ids)
        assert np.max(np.abs(res.v_pu[t] - v_ref)) <= 1e-6
        assert res.p_slack_kw[t] == pytest.approx(p_ref_kw, abs=1e-5)


@pytest.fixture(scope="module")
def landnetz_file(tmp_path_factory):
    from plant_sim.grid.feeder_io import write_feeder

    path = tmp_path_factory.mktemp("kerber") / "landnetz.json"
    write_feeder(from_pandapower(pn.create_kerber_landnetz_kabel_1()), path)
    return path


def _simulate(*args: str):
    from typer.testing import CliRunner

    from pvdr.cli import app

    return CliRunner().invoke(app, ["simulate", *args])


def test_a_closed_loop_day_on_a_kerber_net(landnetz_file):
    """The embedded year mapped onto the net's 8 households, one heater each; at 500 % penetration the
    backflow limit binds and the controller and the guard hold it; the closed loop's invariants hold (they
    raise otherwise)."""
    res = _simulate(
        "--feeder", str(landnetz_file), "--mode", "perfect", "--penetration", "5.0", "--p-min-kw", "-40",
        "--start", "2015-06-20", "--days", "1", "--json",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output[res.output.index("{") :])
    assert summary["unmet_hot_water_kwh"] == 0.0
    assert summary["min_transformer_power_kw"] >= -40.0 - 1e-6
    assert summary["energy_shed_kwh"] > 0.0 and summary["guard_heater_energy_kwh"] > 0.0
    assert summary["ewh_energy_kwh"] > 8 * 1.03  # the heaters took PV beyond the day's hot water


def test_the_paper_mode_on_another_feeder_needs_its_backflow_limit(landnetz_file):
    res = _simulate("--feeder", str(landnetz_file), "--mode", "perfect", "--days", "1")
    assert res.exit_code == 2
    assert "--p-min-kw" in res.output and "feeder-report" in res.output


def test_switches_are_read_as_they_stand():
    """Closed line and transformer switches change nothing; an open line switch takes its line out; an open
    transformer switch and a closed bus-bus switch are refused naming the switch."""
    net = _net_with_loads()
    plain = from_pandapower(net)
    closed = copy.deepcopy(net)
    for ln in closed.line.index:
        pp.create_switch(closed, int(closed.line.at[ln, "from_bus"]), int(ln), et="l", closed=True)
    pp.create_switch(closed, int(net.trafo.lv_bus.iloc[0]), int(net.trafo.index[0]), et="t", closed=True)
    got = from_pandapower(closed)
    assert np.array_equal(got.bus, plain.bus) and np.array_equal(got.line, plain.line)
    # an open switch on a line at the end of a branch cuts its far bus off
    ends = [ln for ln in net.line.index if int(net.line.at[ln, "to_bus"]) not in set(net.line.from_bus)]
    opened = copy.deepcopy(net)
    pp.create_switch(opened, int(net.line.at[ends[0], "from_bus"]), int(ends[0]), et="l", closed=False)
    with pytest.raises(FeederValidationError, match="not connected to the slack bus"):
        from_pandapower(opened)
    no_supply = copy.deepcopy(net)
    pp.create_switch(no_supply, int(net.trafo.lv_bus.iloc[0]), int(net.trafo.index[0]), et="t", closed=False)
    with pytest.raises(FeederValidationError, match=r"switch 0: open transformer switch"):
        from_pandapower(no_supply)
    bus_bus = copy.deepcopy(net)
    b = net.load.bus.to_numpy()
    pp.create_switch(bus_bus, int(b[0]), int(b[1]), et="b", closed=True)
    with pytest.raises(FeederValidationError, match=r"switch 0: closed bus-bus switches are not supported"):
        from_pandapower(bus_bus)
    open_bus_bus = copy.deepcopy(net)
    pp.create_switch(open_bus_bus, int(b[0]), int(b[1]), et="b", closed=False)
    assert np.array_equal(from_pandapower(open_bus_bus).line, plain.line)


def test_a_load_at_an_unknown_or_cut_away_bus_is_refused_naming_it():
    net = _net_with_loads()
    unknown = copy.deepcopy(net)
    unknown.load.loc[unknown.load.index[0], "bus"] = 9999
    with pytest.raises(FeederValidationError, match=r"load 0: at an unknown bus \(9999\)"):
        from_pandapower(unknown)
    mv = copy.deepcopy(net)
    hv = int(net.trafo.hv_bus.iloc[0])
    pp.create_load(mv, hv, p_mw=0.01)
    with pytest.raises(FeederValidationError, match=rf"at a bus outside the LV feeder \({hv}\)"):
        from_pandapower(mv)
