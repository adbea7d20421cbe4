"""Year-long power flow: accuracy against pandapower Newton-Raphson, identities, chunking, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sim.errors import PlantSimError
from plant_sim.grid.feeder_io import feeder_from_dict, load_reference_feeder, to_pandapower
from plant_sim.grid.powerflow import PowerFlowEngine, PowerFlowError, run_power_flow

TAN_PHI_LOAD = np.tan(np.arccos(0.97))


@pytest.fixture(scope="module")
def feeder():
    return load_reference_feeder()


def synthetic_injections(n_bus: int, n_t: int = 2880, kwp_per_bus: float = 15.0, seed: int = 7):
    """Two days of minute data: noisy household load and a clear-sky-ish PV bell [kW], [kvar]."""
    rng = np.random.default_rng(seed)
    minute = np.arange(n_t) % 1440
    load = 3.0 + 2.5 * np.sin(2 * np.pi * (minute - 1080) / 1440) ** 2
    p_load = load[:, None] * rng.uniform(0.3, 2.0, (n_t, n_bus))
    pv = np.clip(np.sin(np.pi * (minute - 360) / 720), 0.0, None) * rng.uniform(0.9, 1.0, n_t)
    p_kw = p_load - kwp_per_bus * pv[:, None]
    q_kvar = p_load * TAN_PHI_LOAD
    # One snapshot of the DACHCZ worst case: no load, all PV at rated power.
    p_kw[n_t // 4] = -kwp_per_bus
    q_kvar[n_t // 4] = 0.0
    return p_kw, q_kvar


SAMPLE_T = 2880


@pytest.fixture(scope="module")
def reference_sample(feeder):
    """~10 snapshots solved by pandapower Newton-Raphson (lightsim2grid off, 1e-10 MVA)."""
    import pandapower as pp

    p_kw, q_kvar = synthetic_injections(feeder.n_load_bus, n_t=SAMPLE_T)
    p_slack_approx = p_kw.sum(axis=1)
    rng = np.random.default_rng(1)
    sample = np.unique(
        np.r_[np.argmin(p_slack_approx), np.argmax(p_slack_approx), rng.choice(SAMPLE_T, 8, replace=False)]
    )
    net = to_pandapower(feeder, p_kw[0], q_kvar[0])
    refs = []
    for t in sample:
        net.load["p_mw"] = p_kw[t] / 1e3
        net.load["q_mvar"] = q_kvar[t] / 1e3
        pp.runpp(net, algorithm="nr", lightsim2grid=False, tolerance_mva=1e-10, init="flat", numba=False)
        refs.append(
            (
                net.res_bus["vm_pu"].to_numpy()[feeder.load_mask],
                float(net.res_line["pl_mw"].sum()) * 1e3,
                float(net.res_ext_grid["p_mw"].iloc[0]) * 1e3,
            )
        )
    return p_kw, q_kvar, sample, refs


@pytest.mark.parametrize("method", ["iterative_current", "newton_raphson"])
def test_matches_pandapower_newton_raphson(feeder, reference_sample, method):
    p_kw, q_kvar, sample, refs = reference_sample
    res = run_power_flow(feeder, p_kw, q_kvar, method=method, v_dtype=np.float64, chunk_size=1000)
    reverse = int(np.argmin(res.p_slack_kw))
    assert reverse == SAMPLE_T // 4  # the strongest reverse flow (the DACHCZ snapshot) is in the sample
    assert reverse in sample
    for t, (v_ref, loss_ref, slack_ref) in zip(sample, refs, strict=True):
        assert np.max(np.abs(res.v_pu[t] - v_ref)) <= 1e-6
        assert res.p_loss_kw[t] == pytest.approx(loss_ref, rel=1e-3, abs=1e-6)
        assert res.p_slack_kw[t] == pytest.approx(slack_ref, rel=1e-6, abs=1e-6)


def test_energy_balance_and_reductions(feeder):
    p_kw, q_kvar = synthetic_injections(feeder.n_load_bus, n_t=500)
    res = run_power_flow(feeder, p_kw, q_kvar, v_dtype=np.float64, line_loading=True)
    assert res.v_pu.shape == (500, feeder.n_load_bus)
    np.testing.assert_allclose(res.p_slack_kw, p_kw.sum(axis=1) + res.p_loss_kw, rtol=0, atol=1e-9)
    assert (res.p_loss_kw > 0).all()
    v_all = np.c_[np.full(500, feeder.v_slack_pu), res.v_pu]
    np.testing.assert_allclose(res.v_max_pu, v_all.max(axis=1), atol=1e-9)
    np.testing.assert_allclose(res.v_min_pu, v_all.min(axis=1), atol=1e-9)
    np.testing.assert_allclose(res.max_rise_pu, res.v_max_pu - 1.01)
    assert res.line_loading_max.shape == (feeder.n_line,)
    assert (res.line_loading_max > 0).all() and (res.line_loading_max < 1).all()
    assert res.n_snapshots == 500


def test_chunking_threads_and_reductions_agree(feeder):
    p_kw, q_kvar = synthetic_injections(feeder.n_load_bus, n_t=600)
    engine = PowerFlowEngine(feeder)
    full = engine.run(p_kw, q_kvar, v_dtype=np.float64)
    chunked = engine.run(p_kw, q_kvar, v_dtype=np.float64, chunk_size=77, threads=2)
    reduced = engine.run(p_kw, q_kvar, keep_v=False)
    np.testing.assert_allclose(chunked.v_pu, full.v_pu, atol=1e-12)
    np.testing.assert_allclose(chunked.p_loss_kw, full.p_loss_kw, atol=1e-9)
    assert reduced.v_pu is None
    np.testing.assert_allclose(reduced.v_min_pu, full.v_min_pu, atol=1e-12)
    assert full.v_pu.dtype == np.float64 and engine.run(p_kw[:3], q_kvar[:3]).v_pu.dtype == np.float32


def test_single_snapshot_and_zero_injection(feeder):
    res = run_power_flow(feeder, np.zeros(feeder.n_load_bus))
    assert res.v_pu.shape == (1, feeder.n_load_bus)
    # No load: only the cable capacitance acts; its rise is far below 1e-4 p.u. at 400 V.
    assert np.abs(res.v_pu - 1.01).max() < 1e-4
    assert abs(res.p_loss_kw[0]) < 1e-3


def test_two_bus_hand_solution():
    # Pure resistance R, load P at the far end: V2^2 - V1 V2 + P R = 0 (line-to-line volts, balanced).
    r_ohm, p_w, v1 = 0.1, 60e3, 404.0
    feeder = feeder_from_dict(
        {
            "slack": {"bus": 0, "v_pu": 1.01},
            "buses": [{"id": 0}, {"id": 1, "households": 1}],
            "lines": [
                {
                    "id": 1,
                    "from_bus": 0,
                    "to_bus": 1,
                    "r_ohm_per_km": r_ohm,
                    "x_ohm_per_km": 0.0,
                    "i_max_a": 400,
                    "length_km": 1.0,
                }
            ],
        }
    )
    res = run_power_flow(feeder, [p_w / 1e3], v_dtype=np.float64, method="newton_raphson", tolerance_pu=1e-12)
    v2 = (v1 + np.sqrt(v1**2 - 4 * p_w * r_ohm)) / 2
    assert res.v_pu[0, 0] == pytest.approx(v2 / 400, abs=1e-9)
    assert res.p_loss_kw[0] == pytest.approx((p_w / v2) ** 2 * r_ohm / 1e3, rel=1e-8)


def test_bad_inputs(feeder):
    with pytest.raises(ValueError, match="shape"):
        run_power_flow(feeder, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="finite"):
        run_power_flow(feeder, np.full((2, feeder.n_load_bus), np.nan))
    with pytest.raises(ValueError, match="method"):
        PowerFlowEngine(feeder, method="gauss_seidel")


def test_divergence_is_a_power_flow_error(feeder):
    with pytest.raises(PowerFlowError) as err:
        run_power_flow(feeder, np.full((3, feeder.n_load_bus), 5e3))
    assert isinstance(err.value, PlantSimError)


@settings(max_examples=25, deadline=None)
@given(st.data())
def test_random_feeders_physics(data):
    """Pure load lowers, pure PV (cos phi 1) raises every voltage; losses are positive; one-snapshot batches
    agree with the multi-snapshot batch."""
    n = data.draw(st.integers(min_value=2, max_value=15))
    parents = [data.draw(st.integers(min_value=0, max_value=k - 1)) for k in range(1, n)]
    lines = [
        {
            "id": 100 + k,
            "from_bus": p,
            "to_bus": k,
            "r_ohm_per_km": 0.3,
            "x_ohm_per_km": 0.08,
            "i_max_a": 250,
            "length_km": data.draw(st.floats(min_value=0.01, max_value=0.1)),
        }
        for k, p in enumerate(parents, start=1)
    ]
    feeder = feeder_from_dict(
        {"slack": {"bus": 0, "v_pu": 1.0}, "buses": [{"id": k} for k in range(n)], "lines": lines}
    )
    p_kw = np.asarray(data.draw(st.lists(st.floats(0.1, 5.0), min_size=n - 1, max_size=n - 1)))
    res = run_power_flow(
        feeder, np.stack([p_kw, -p_kw]), np.stack([0.3 * p_kw, 0 * p_kw]), v_dtype=np.float64
    )
    assert (res.v_pu[0] < 1.0).all() and (res.v_pu[1] > 1.0).all()
    assert (res.p_loss_kw > 0).all()
    one = run_power_flow(feeder, -p_kw, v_dtype=np.float64)
    np.testing.assert_allclose(one.v_pu[0], res.v_pu[1], atol=1e-12)
