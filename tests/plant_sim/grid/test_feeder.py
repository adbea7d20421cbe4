"""Feeder model, feeder file, validation errors, pandapower round trip, the calibrated reference feeder."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sim.errors import FeederValidationError
from plant_sim.grid.cable_types import CABLE_TYPES, get_cable_type
from plant_sim.grid.feeder import Feeder, empty_buses, empty_lines, validate_feeder
from plant_sim.grid.feeder_io import (
    feeder_from_dict,
    feeder_to_dict,
    from_pandapower,
    load_reference_feeder,
    read_feeder,
    to_pandapower,
    write_feeder,
)
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.studies.dachcz import max_rise_at


@pytest.fixture(scope="module")
def reference():
    return load_reference_feeder()


def small_dict() -> dict:
    """busbar 0 - 1 - 2, and 1 - 3."""
    return {
        "format": "pvdr-feeder",
        "version": 1,
        "name": "small",
        "slack": {"bus": 0, "v_pu": 1.0},
        "buses": [
            {"id": 0, "name": "busbar"},
            {"id": 1, "households": 4, "has_ewh": True},
            {"id": 2, "households": 6},
            {"id": 3, "households": 0},
        ],
        "lines": [
            {"id": 10, "from_bus": 0, "to_bus": 1, "cable_type": "NAYY 4x150 SE", "length_km": 0.2},
            {"id": 11, "from_bus": 1, "to_bus": 2, "cable_type": "NAYY 4x50 SE", "length_km": 0.05},
            {
                "id": 12,
                "from_bus": 1,
                "to_bus": 3,
                "r_ohm_per_km": 0.3,
                "x_ohm_per_km": 0.08,
                "i_max_a": 250,
                "length_km": 0.1,
            },
        ],
    }


def problems(exc_info) -> list[str]:
    return [f"{i.element}: {i.problem}" for i in exc_info.value.issues]


# --- the reference feeder ---------------------------------------------------------------------------


def test_reference_feeder_structure(reference):
    assert reference.n_bus == 21 and reference.n_line == 20 and reference.n_load_bus == 20
    assert reference.slack_bus == 0 and reference.v_slack_pu == 1.01 and reference.u_rated_v == 400.0
    np.testing.assert_array_equal(reference.load_bus_ids, np.arange(1, 21))
    assert reference.households.sum() == 200 and (reference.households == 10).all()
    assert reference.has_ewh.all()
    np.testing.assert_allclose(reference.pv_share, 0.05)
    np.testing.assert_array_equal(np.bincount(reference.feeder_index()), [10, 10])  # two radial feeders
    assert set(reference.line["cable_type"]) <= set(CABLE_TYPES)
    # trunk with short side branches: busbar has 2 lines, some buses have 2 children
    assert 0.2 < reference.path_length_km().max() < 0.6
    assert (reference.line["length_km"] > 0.01).all() and (reference.line["length_km"] < 0.2).all()
    cable = get_cable_type(str(reference.line["cable_type"][0]))
    assert reference.line["r_ohm"][0] == pytest.approx(cable.r_ohm_per_km * reference.line["length_km"][0])


def test_reference_feeder_dachcz_calibration(reference):
    rise = max_rise_at(reference, 8.65 * 20)[0]
    assert rise == pytest.approx(0.03, abs=1e-4)


@pytest.mark.parametrize("split", ["uniform", "random", "far_end", "feeder_55_45"])
def test_reference_feeder_peak_voltage(reference, split):
    rng = np.random.default_rng(3)
    weights = {
        "uniform": np.ones(20),
        "random": rng.uniform(0.7, 1.3, 20),
        "far_end": np.tile(np.linspace(0.8, 1.2, 10), 2),
        "feeder_55_45": np.r_[np.full(10, 1.1), np.full(10, 0.9)],
    }[split]
    p_kw = 220.0 * weights / weights.sum()
    res = PowerFlowEngine(reference).run(p_kw, p_kw * np.tan(np.arccos(0.97)), line_loading=True)
    assert res.v_min_pu[0] >= 0.96
    assert res.line_loading_max.max() < 1.0


def test_reference_feeder_matches_calibration_metadata(reference):
    cal = reference.meta["calibration"]
    base = cal["base_lengths_km"]
    for ln in reference.line:
        assert ln["length_km"] == pytest.approx(base[str(ln["id"])] * cal["length_scale"], rel=1e-9)


# --- file I/O ----------------------------------------------------------------------------------------


def test_file_round_trip(tmp_path, reference):
    path = tmp_path / "ref.json"
    write_feeder(reference, path)
    back = read_feeder(path)
    for name in reference.bus.dtype.names:
        np.testing.assert_array_equal(back.bus[name], reference.bus[name])
    for name in reference.line.dtype.names:
        if reference.line.dtype[name].kind == "f":
            np.testing.assert_allclose(back.line[name], reference.line[name], rtol=1e-11)
        else:
            np.testing.assert_array_equal(back.line[name], reference.line[name])
    assert back.slack_bus == reference.slack_bus and back.v_slack_pu == reference.v_slack_pu
    assert json.loads(path.read_text())["lines"][0]["cable_type"] == "NAYY 4x150 SE"


def test_small_feeder_defaults():
    f = feeder_from_dict(small_dict())
    np.testing.assert_array_equal(f.load_bus_ids, [1, 2, 3])
    np.testing.assert_allclose(f.pv_share, [0.5, 0.5, 0.0])  # PV evenly over buses with households
    assert f.line["r_ohm"][2] == pytest.approx(0.03) and f.line["c_nf"][2] == 0.0
    assert f.line["cable_type"][2] == ""
    d = feeder_to_dict(f)
    assert d["lines"][2]["r_ohm_per_km"] == pytest.approx(0.3)
    assert feeder_from_dict(d).line["r_ohm"][2] == pytest.approx(0.03)
    np.testing.assert_allclose(f.path_length_km(), [0.2, 0.25, 0.3])
    np.testing.assert_array_equal(f.feeder_index(), [0, 0, 0])
    scaled = f.with_length_scale(2.0)
    assert scaled.line["x_ohm"][0] == pytest.approx(2 * f.line["x_ohm"][0])
    with pytest.raises(ValueError):
        f.bus["households"][0] = 3  # read-only arrays


def test_invalid_json_file(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(FeederValidationError, match="not valid JSON"):
        read_feeder(path)


# --- validation: one error per kind, and all at once -------------------------------------------------


def mutate(fn) -> dict:
    d = copy.deepcopy(small_dict())
    fn(d)
    return d


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (lambda d: d["lines"].pop(2), "bus 3: not connected to the slack bus"),
        (
            lambda d: d["lines"].append(
                {"id": 13, "from_bus": 2, "to_bus": 3, "cable_type": "NAYY 4x50 SE", "length_km": 0.1}
            ),
            "line 13: closes a loop",
        ),
        (
            lambda d: d["lines"][2].update(r_ohm_per_km=0.0, x_ohm_per_km=0.0),
            "line 12: zero or negative impedance",
        ),
        (lambda d: d["lines"][2].update(r_ohm_per_km=-0.1), "line 12: zero or negative impedance"),
        (
            lambda d: d["lines"][1].update(cable_type="NAYY 4x999 SE"),
            "line 11: unknown cable type 'NAYY 4x999 SE'",
        ),
        (lambda d: d["buses"][3].update(id=2), "bus 2: duplicate bus id"),
        (lambda d: d["lines"][2].update(id=11), "line 11: duplicate line id"),
        (lambda d: d.pop("slack"), "slack: missing slack bus"),
        (lambda d: d["slack"].update(bus=99), "slack: slack bus 99 is not a bus"),
        (lambda d: d["lines"][1].update(to_bus=42), "line 11: to_bus 42 is not a bus"),
        (lambda d: d["lines"][1].update(to_bus=1), "line 11: connects bus 1 to itself"),
        (lambda d: d["lines"][0].update(length_km=0.0), "line 10: length must be positive"),
        (lambda d: d["lines"][2].pop("i_max_a"), "line 12: needs 'i_max_a'"),
        (lambda d: d["lines"][2].pop("x_ohm_per_km"), "line 12: needs a 'cable_type' or both"),
        (lambda d: d["buses"][1].update(households=-1), "bus 1: negative number of households"),
        (lambda d: d["buses"][1].update(pv_share=0.7), "feeder: PV shares must sum to 1"),
        (lambda d: d["buses"][1].update(u_rated_v=230.0), "feeder: all buses must share one rated voltage"),
    ],
)
def test_each_validation_error(change, expected):
    with pytest.raises(FeederValidationError) as err:
        feeder_from_dict(mutate(change))
    found = problems(err)
    assert any(p.startswith(expected) for p in found), found


def test_all_issues_raised_at_once():
    def many(d):
        d.pop("slack")
        d["lines"][1]["cable_type"] = "unknown"
        d["lines"][2].update(r_ohm_per_km=0.0, x_ohm_per_km=0.0)
        d["buses"].append({"id": 7})
        d["buses"].append({"id": 7})

    with pytest.raises(FeederValidationError) as err:
        feeder_from_dict(mutate(many))
    found = problems(err)
    for expected in (
        "slack: missing slack bus",
        "line 11: unknown cable type",
        "line 12: zero or negative impedance",
        "bus 7: duplicate bus id",
    ):
        assert any(p.startswith(expected) for p in found), found
    assert str(err.value).count(";") == len(found) - 1


def test_validate_returns_issues_without_raising():
    bus = empty_buses(2)
    bus["id"] = [0, 1]
    bus["u_rated_v"] = 400.0
    line = empty_lines(1)
    line[0] = (1, 0, 1, 0.01, 0.0, 0.0, 100.0, 0.1, "")
    assert validate_feeder(bus, line, 0) == []
    line["r_ohm"] = 0.0
    issues = validate_feeder(bus, line, 0)
    assert [i.element for i in issues] == ["line 1"]
    with pytest.raises(FeederValidationError):
        Feeder("x", bus, line, 0)
    assert validate_feeder(np.zeros(2), line, 0)[0].problem.startswith("bus/line arrays")


def test_unknown_cable_type_lookup():
    with pytest.raises(KeyError, match="unknown cable type"):
        get_cable_type("NYY 4x10")


# --- pandapower ----------------------------------------------------------------------------------------


def test_pandapower_round_trip(reference):
    net = to_pandapower(reference, np.full(20, 2.0), np.full(20, 0.5))
    assert len(net.bus) == 21 and len(net.line) == 20 and len(net.load) == 20 and len(net.ext_grid) == 1
    assert net.ext_grid["vm_pu"].iloc[0] == 1.01
    assert net.load["p_mw"].sum() == pytest.approx(0.04)
    back = from_pandapower(net)
    for name in reference.bus.dtype.names:
        np.testing.assert_array_equal(back.bus[name], reference.bus[name])
    for name in reference.line.dtype.names:
        if reference.line.dtype[name].kind == "f":
            np.testing.assert_allclose(back.line[name], reference.line[name], rtol=1e-12)
        else:
            np.testing.assert_array_equal(back.line[name], reference.line[name])
    assert back.slack_bus == 0 and back.v_slack_pu == 1.01


def test_pandapower_import_of_a_plain_net_and_its_errors():
    import pandapower as pp

    net = pp.create_empty_network()
    b = [pp.create_bus(net, vn_kv=0.4) for _ in range(4)]
    pp.create_ext_grid(net, b[0], vm_pu=1.0)
    pp.create_line(net, b[0], b[1], length_km=0.1, std_type="NAYY 4x150 SE")
    pp.create_line(net, b[1], b[2], length_km=0.1, std_type="NAYY 4x50 SE")
    pp.create_line(net, b[1], b[3], length_km=0.1, std_type="NAYY 4x50 SE")
    pp.create_sgen(net, b[2], p_mw=0.01)
    pp.create_sgen(net, b[3], p_mw=0.03)
    f = from_pandapower(net, name="plain")
    np.testing.assert_allclose(f.pv_share, [0.0, 0.25, 0.75])
    assert f.line["cable_type"][0] == "NAYY 4x150 SE"

    pp.create_line(net, b[2], b[3], length_km=0.1, std_type="NAYY 4x50 SE")  # loop
    pp.create_bus(net, vn_kv=0.4)  # island
    pp.create_ext_grid(net, b[1])  # second slack
    with pytest.raises(FeederValidationError) as err:
        from_pandapower(net)
    found = problems(err)
    assert any("closes a loop" in p for p in found), found
    assert any("need exactly one in-service ext_grid" in p for p in found), found


# --- topology plot -------------------------------------------------------------------------------------


def test_topology_plot(tmp_path, reference):
    from plant_sim.plots.feeder import plot_feeder

    path = tmp_path / "out" / "topology.png"
    png = plot_feeder(reference, path, dpi=60)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert path.read_bytes() == png
    assert plot_feeder(feeder_from_dict(small_dict()), dpi=40)[:4] == b"\x89PNG"


# --- properties ---------------------------------------------------------------------------------------


@st.composite
def random_trees(draw):
    """A random radial feeder as a feeder-file dict: bus k > 0 hangs on a bus with a smaller number."""
    n = draw(st.integers(min_value=2, max_value=25))
    parents = [draw(st.integers(min_value=0, max_value=k - 1)) for k in range(1, n)]
    cables = sorted(CABLE_TYPES)
    lines = [
        {
            "id": 100 + k,
            "from_bus": p,
            "to_bus": k,
            "cable_type": draw(st.sampled_from(cables)),
            "length_km": draw(st.floats(min_value=0.005, max_value=0.3)),
        }
        for k, p in enumerate(parents, start=1)
    ]
    buses = [{"id": 0}] + [{"id": k, "households": draw(st.integers(0, 12))} for k in range(1, n)]
    return {"slack": {"bus": 0}, "buses": buses, "lines": lines}


@settings(max_examples=40, deadline=None)
@given(random_trees(), st.data())
def test_random_radial_feeders_validate_and_extra_lines_are_loops(tree, data):
    f = feeder_from_dict(tree)
    assert f.n_line == f.n_bus - 1
    assert (f.path_length_km() > 0).all()
    assert feeder_to_dict(feeder_from_dict(feeder_to_dict(f))) == feeder_to_dict(f)
    a = data.draw(st.integers(0, f.n_bus - 1))
    b = data.draw(st.integers(0, f.n_bus - 1).filter(lambda x: x != a))
    tree["lines"].append(
        {"id": 999, "from_bus": a, "to_bus": b, "cable_type": "NAYY 4x50 SE", "length_km": 0.1}
    )
    with pytest.raises(FeederValidationError, match="line 999: closes a loop"):
        feeder_from_dict(tree)


def test_pv_per_bus_follows_the_households_or_the_shares():
    from plant_sim.grid.feeder_io import load_reference_feeder

    f = load_reference_feeder()
    assert np.array_equal(f.pv_kwp_per_bus(0.8), 0.8 * f.households * (f.pv_share > 0))
    data = feeder_to_dict(f)
    far = [b for b in data["buses"] if b["households"] > 0][-2:]
    for b in data["buses"]:
        b["pv_share"] = 0.5 if b in far else 0.0
    g = feeder_from_dict(data)
    kwp = g.pv_kwp_per_bus(0.8)
    assert kwp.sum() == pytest.approx(0.8 * g.households.sum())  # the feeder's PV, on two buses
    assert np.count_nonzero(kwp) == 2 and np.allclose(kwp[kwp > 0], 0.4 * g.households.sum())
