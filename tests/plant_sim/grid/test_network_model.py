"""The feeder as the controller's network, and the linear voltage rise against the AC power flow.

References: the simulator's power flow (power-grid-model, iterative current, 1e-8 p.u.) and, where
pandapower is installed, its Newton-Raphson. The linearised rise is linearised at the busbar voltage, so
it must bound the AC rise from above at every bus (lossless flows and the tangent of the square root both
overstate it) and its error must be second order in the injections. The one thing the model leaves out
that raises the voltage is the cables' shunt capacitance: 4.6e-7 p.u. at zero load on the reference
feeder, hence the tolerance below.
"""

from __future__ import annotations

import numpy as np
import pytest

from controller.linear_voltage import predict_rise_pu, safe_linearisation_pu, voltage_sensitivity
from plant_sim.grid.feeder_io import load_reference_feeder, to_pandapower
from plant_sim.grid.network_model import injection_kw, network_from_feeder
from plant_sim.grid.powerflow import PowerFlowEngine

TAN_PHI_LOAD = np.tan(np.arccos(0.97))
CAPACITIVE_RISE_TOL_PU = 1e-6
"""Allowed understatement [p.u.]: the capacitive rise the lossless series model omits (4.6e-7 p.u.)."""


@pytest.fixture(scope="module")
def feeder():
    return load_reference_feeder()


@pytest.fixture(scope="module")
def engine(feeder):
    return PowerFlowEngine(feeder)


@pytest.fixture(scope="module")
def sens(feeder):
    return voltage_sensitivity(network_from_feeder(feeder), v_lin_pu=feeder.v_slack_pu)


def operating_points(n_bus: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Net load per bus, load positive [kW], [kvar]: PV only, the DACHCZ case, load only, mixed."""
    rng = np.random.default_rng(3)
    mixed_p = rng.uniform(-12.0, 8.0, n_bus)
    feeder_split = np.r_[np.full(n_bus // 2, -10.0), np.full(n_bus - n_bus // 2, 6.0)]
    return {
        "small_pv": (np.full(n_bus, -0.5), np.zeros(n_bus)),
        "pv_4kw": (np.full(n_bus, -4.0), np.zeros(n_bus)),
        "dachcz": (np.full(n_bus, -8.65), np.zeros(n_bus)),
        "peak_load": (np.full(n_bus, 11.0), np.full(n_bus, 11.0 * TAN_PHI_LOAD)),
        "mixed": (mixed_p, np.clip(mixed_p, 0, None) * TAN_PHI_LOAD),
        "pv_feeder1_load_feeder2": (feeder_split, np.clip(feeder_split, 0, None) * TAN_PHI_LOAD),
    }


def test_adapter_keeps_topology_impedance_and_order(feeder):
    net = network_from_feeder(feeder)
    assert net.bus_ids.tolist() == feeder.bus["id"].tolist()
    assert net.injection_bus_ids.tolist() == feeder.load_bus_ids.tolist()
    np.testing.assert_array_equal(net.line_r_ohm, feeder.line["r_ohm"])
    np.testing.assert_array_equal(net.line_x_ohm, feeder.line["x_ohm"])
    assert net.slack_bus == feeder.slack_bus and net.v_nom_v == 400.0
    assert net.transformer_r_ohm == 0.0 and net.transformer_x_ohm == 0.0
    # Feeder membership agrees with the simulator's own derivation (docs/feeder.md: 1-10, 11-20).
    assert net.feeder_of_bus[1:].tolist() == feeder.feeder_index().tolist()
    assert net.far_end_bus_ids.tolist() == [7, 8, 10, 16, 18, 19, 20]
    assert injection_kw(np.array([2.0, -3.0])).tolist() == [-2.0, 3.0]


def test_path_resistance_matches_the_feeder_table(feeder, sens):
    """Bus 7's path resistance from docs/feeder.md's line table: lines 1-7, 108.79 mohm."""
    col = feeder.load_bus_ids.tolist().index(7)
    r_path_ohm = (25.58 + 7.67 + 10.59 + 13.24 + 11.92 + 21.22 + 18.57) * 1e-3
    assert sens.r_pu_per_kw[col, col] == pytest.approx(r_path_ohm * 1e3 / 400**2 / 1.01, rel=1e-3)


@pytest.mark.parametrize("case", list(operating_points(20)))
def test_linear_rise_bounds_the_ac_rise(feeder, engine, sens, case):
    p_kw, q_kvar = operating_points(feeder.n_load_bus)[case]
    res = engine.run(p_kw, q_kvar, v_dtype=np.float64)
    ac = res.v_pu[0] - feeder.v_slack_pu
    lin = predict_rise_pu(sens, injection_kw(p_kw), injection_kw(q_kvar))
    err = lin - ac
    assert np.all(err >= -CAPACITIVE_RISE_TOL_PU), f"understates by {-err.min():.2e} p.u."
    # Second order: the gap stays below 2 x (largest |rise|)^2 (measured: about 0.9 x).
    assert err.max() <= 2.0 * np.abs(lin).max() ** 2 + 1e-7


def test_error_is_small_at_small_injections_and_grows_quadratically(feeder, engine, sens):
    """Measured from the AC rise at zero injection (the capacitive rise), the gap is quadratic."""
    v_zero = engine.run(np.zeros(feeder.n_load_bus), v_dtype=np.float64).v_pu[0]
    assert 0 < np.max(v_zero - feeder.v_slack_pu) < CAPACITIVE_RISE_TOL_PU
    gaps = []
    for kw in (0.5, 1.0, 2.0, 4.0):
        p_kw = np.full(feeder.n_load_bus, -kw)
        ac = engine.run(p_kw, v_dtype=np.float64).v_pu[0] - v_zero
        gaps.append(float(np.max(predict_rise_pu(sens, -p_kw) - ac)))
    assert gaps[0] < 5e-6
    ratios = np.array(gaps[1:]) / np.array(gaps[:-1])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios  # twice the injection, four times the gap


def test_dachcz_point(feeder, engine, sens):
    """At the calibration point (8.65 kW PV per bus, no load) the AC rise is 3.00 % at bus 7; the linear
    model says 3.08 % (measured 0.0308), conservative by under 0.1 percentage points."""
    p_kw = np.full(feeder.n_load_bus, -8.65)
    ac = engine.run(p_kw, v_dtype=np.float64).v_pu[0] - feeder.v_slack_pu
    lin = predict_rise_pu(sens, -p_kw)
    assert ac.max() == pytest.approx(0.03, abs=1e-5)
    assert 0.0 < lin.max() - ac.max() < 0.001
    assert int(np.argmax(lin)) == int(np.argmax(ac))


def test_linear_rise_against_pandapower_newton_raphson(feeder, sens):
    pp = pytest.importorskip("pandapower")
    for case, (p_kw, q_kvar) in operating_points(feeder.n_load_bus).items():
        net = to_pandapower(feeder, p_kw, q_kvar)
        pp.runpp(net, algorithm="nr", lightsim2grid=False, tolerance_mva=1e-10, init="flat", numba=False)
        vm_pu = dict(zip(net.bus["pvdr_id"].tolist(), net.res_bus["vm_pu"].tolist(), strict=True))
        ac = np.array([vm_pu[b] for b in feeder.load_bus_ids.tolist()]) - feeder.v_slack_pu
        lin = predict_rise_pu(sens, injection_kw(p_kw), injection_kw(q_kvar))
        err = lin - ac
        assert np.all(err >= -CAPACITIVE_RISE_TOL_PU), case
        assert err.max() <= 2.0 * np.abs(lin).max() ** 2 + 1e-7, case


def test_safe_linearisation_catches_every_node_over_the_limit(feeder, engine):
    """Random snapshots around the limit (PV 6-16 kW, load 0-4 kW per bus, PV cos phi 1, load 0.97):
    wherever the AC rise exceeds 3 %, the model linearised at 1.025 p.u. exceeds it too."""
    limit = 0.03
    v_lin = safe_linearisation_pu(feeder.v_slack_pu, limit)
    sens = voltage_sensitivity(network_from_feeder(feeder), v_lin_pu=v_lin)
    rng = np.random.default_rng(11)
    n = feeder.n_load_bus
    pv_kw = rng.uniform(6.0, 16.0, (4000, 1)) * rng.uniform(0.6, 1.0, (4000, n))
    load_kw = rng.uniform(0.0, 4.0, (4000, n))
    p_kw, q_kvar = load_kw - pv_kw, load_kw * TAN_PHI_LOAD
    ac = engine.run(p_kw, q_kvar, v_dtype=np.float64).v_pu - feeder.v_slack_pu
    lin = predict_rise_pu(sens, injection_kw(p_kw), injection_kw(q_kvar))
    over = ac > limit
    assert over.sum() > 1000  # the sample does reach the limit
    assert np.all(lin[over] >= ac[over])
    # Less conservative than the tangent model, and still within 0.2 percentage points near the limit.
    near = (ac > 0.025) & (ac <= 0.035)
    assert 0 < np.max(lin[near] - ac[near]) < 0.002
