"""The ``voltage`` and ``feeder_heads`` real-time guards on hand-built minutes of the reference feeder.

Every bus has 10 kWp of PV and a 4.5 kW heater; at 1 kW/kWp the farthest bus of feeder A (0.335 km) rises
0.0329 p.u. over the busbar, each feeder exports 95 kW (sum of its buses' net load) and the transformer
186 kW.
"""

import numpy as np
import pytest

from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.grid.network_model import bus_feeder, rise_sensitivity_pu_per_kw
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.loop.guard import GuardParams, head_rows, sensitivity_order, shed_rows, voltage_rows
from plant_sim.loop.plant import PlantConfig, run_block

CAP_KWH = 10.3
P_RATED_KW = 4.5
LIMIT_PU = 0.03
P_MIN_KW = -219.0  # the transformer's limit: never passed in these minutes


@pytest.fixture(scope="module")
def engine():
    return PowerFlowEngine(load_reference_feeder())


@pytest.fixture(scope="module")
def feeder_of(engine):
    return bus_feeder(engine.feeder)


@pytest.fixture(scope="module")
def r_pu_per_kw(engine):
    return rise_sensitivity_pu_per_kw(engine.feeder, LIMIT_PU)


def _config(engine, guard_limit, **kw):
    n = engine.feeder.n_load_bus
    extra = {}
    if guard_limit == "voltage":
        extra["v_sens_pu_per_kw"] = rise_sensitivity_pu_per_kw(engine.feeder, LIMIT_PU)
    if guard_limit == "feeder_heads":
        extra["bus_feeder"] = bus_feeder(engine.feeder)
        extra["p_min_head_kw"] = kw.pop("p_min_head_kw")
    return PlantConfig(
        kwp_per_bus=np.full(n, 10.0),
        ewh_capacity_kwh=np.full(n, CAP_KWH),
        ewh_p_rated_kw=np.full(n, P_RATED_KW),
        ewh_groups=tuple(np.array([i]) for i in range(n)),
        pv_groups=tuple(np.array([i]) for i in range(n)),
        p_min_kw=P_MIN_KW,
        bus_distance_km=engine.feeder.path_length_km(),
        v_rise_limit_pu=LIMIT_PU,
        guard_limit=guard_limit,
        **extra,
        **kw,
    )


def _run(engine, cfg, soc, pv, m=1, held=None):
    n = engine.feeder.n_load_bus
    pv_pu = np.full(m, pv) if np.isscalar(pv) else np.asarray(pv, dtype=float)
    p_load = np.full((m, n), 0.5)
    return run_block(
        cfg,
        engine,
        np.asarray(soc, dtype=float),
        p_load,
        0.0 * p_load,
        pv_pu,
        0.0 * pv_pu,
        np.zeros((m, n)),
        np.zeros((m, n), dtype=bool),
        np.full((m, n), np.inf),
        guard_held_min=held,
    )


def _ac_rise_pu(engine, plant):
    """Every load bus's rise over the busbar, by the AC power flow of what the plant did, (m, n) [p.u.]."""
    p = 0.5 + plant.ewh_p_kw - plant.pv_kw
    v = engine.run(p, keep_v=True, v_dtype=np.float64).v_pu
    return v - engine.feeder.v_slack_pu


def _head_kw(plant, feeder_of):
    """Each feeder head's power (sum of its buses' net load), (m, 2) [kW]."""
    p = 0.5 + plant.ewh_p_kw - plant.pv_kw
    return np.stack([p[:, feeder_of == f].sum(axis=1) for f in (0, 1)], axis=1)


def test_without_guard_the_far_bus_passes_the_limit(engine):
    cfg = _config(engine, "voltage", guard=False)
    res = _run(engine, cfg, np.full(engine.feeder.n_load_bus, 2.0), 1.0)
    rise = _ac_rise_pu(engine, res.plant)[0]
    assert 0.031 < rise.max() < 0.035
    assert int(np.argmax(rise)) == int(np.argmax(engine.feeder.path_length_km()))
    assert res.plant.p_transformer_kw[0] > P_MIN_KW


def test_voltage_heaters_by_sensitivity_absorb_without_pv_shed(engine, r_pu_per_kw):
    n = engine.feeder.n_load_bus
    cfg = _config(engine, "voltage")
    soc = np.full(n, 2.0)
    res = _run(engine, cfg, soc, 1.0)
    on = np.flatnonzero(res.plant.ewh_guard_on[0])
    worst = int(np.argmax(engine.feeder.path_length_km()))
    # the heaters picked are the first ones in descending sensitivity to the worst bus
    order = sensitivity_order(r_pu_per_kw[worst], soc / CAP_KWH, None)
    assert set(on) == set(order[: on.size])
    assert worst in on and on.size == 2  # one heater at the far end covers 0.0029 p.u. of the 0.0030 needed
    assert res.plant.shed_realtime_kw.sum() == 0.0
    rise = _ac_rise_pu(engine, res.plant)[0]
    assert rise.max() <= LIMIT_PU - cfg.guard_params.v_tol_pu + 1e-7
    assert res.plant.n_nodes_over_limit[0] == 0
    # the estimate was enough: no heater beyond what covers the deficit by COVER_MARGIN
    assert rise.max() > LIMIT_PU - 0.003


def test_voltage_pv_is_shed_where_the_heaters_cannot_absorb(engine, feeder_of, r_pu_per_kw):
    n = engine.feeder.n_load_bus
    cfg = _config(engine, "voltage")
    res = _run(engine, cfg, np.full(n, CAP_KWH), 1.0)  # every tank full
    assert res.plant.ewh_guard_on.sum() == 0
    shed = res.plant.shed_realtime_kw[0]
    assert shed.sum() > 0.0
    # shed only where it lowers the worst rise: feeder A's units, the most sensitive first
    assert np.all(shed[feeder_of == 1] == 0.0)
    worst = int(np.argmax(engine.feeder.path_length_km()))
    assert shed[worst] == shed.max()
    rise = _ac_rise_pu(engine, res.plant)[0]
    assert rise.max() <= LIMIT_PU - cfg.guard_params.v_tol_pu + 1e-7
    assert shed.sum() < 15.0  # a few kW at the far end, not a feeder-wide cut


def test_voltage_guard_holds_the_limit_in_a_strong_spike(engine):
    n = engine.feeder.n_load_bus
    cfg = _config(engine, "voltage")
    soc = np.full(n, CAP_KWH)
    soc[[2, 12]] = 5.0
    res = _run(engine, cfg, soc, np.array([1.6, 2.0, 1.2]), m=3)
    rise = _ac_rise_pu(engine, res.plant)
    assert rise.max() <= LIMIT_PU - cfg.guard_params.v_tol_pu + 1e-7
    assert np.all(res.plant.n_nodes_over_limit == 0)
    assert res.plant.ewh_guard_on[:, [2]].all()  # the heater with room first, then PV
    assert np.all(res.plant.pv_kw >= -1e-12)
    assert np.all(res.plant.soc_kwh <= CAP_KWH + 1e-12)


def test_feeder_head_guard_acts_only_on_the_violating_feeder(engine, feeder_of):
    n = engine.feeder.n_load_bus
    cfg = _config(engine, "feeder_heads", p_min_head_kw=(-300.0, -92.0))  # B exports 3 kW too much
    soc = np.full(n, 2.0)
    soc[19] = 1.0  # buses 15 and 19 are B's farthest (0.281 km): the emptier one goes first
    res = _run(engine, cfg, soc, 1.0)
    on = np.flatnonzero(res.plant.ewh_guard_on[0])
    assert list(on) == [19]
    assert res.plant.shed_realtime_kw.sum() == 0.0
    head = _head_kw(res.plant, feeder_of)[0]
    assert head[1] >= -92.0 - cfg.guard_tol_kw
    assert res.plant.p_transformer_kw[0] > P_MIN_KW  # the transformer was never the problem


def test_feeder_head_pv_shed_from_that_feeder_in_proportion(engine, feeder_of):
    n = engine.feeder.n_load_bus
    cfg = _config(engine, "feeder_heads", p_min_head_kw=(-300.0, -80.0))
    soc = np.full(n, CAP_KWH)
    res = _run(engine, cfg, soc, 1.0)
    shed = res.plant.shed_realtime_kw[0]
    assert np.all(shed[feeder_of == 0] == 0.0)
    np.testing.assert_allclose(shed[feeder_of == 1], shed[feeder_of == 1][0])  # equal units, equal shed
    np.testing.assert_allclose(shed.sum(), 15.0, atol=1e-6)  # exactly the deficit (the rows are exact)
    head = _head_kw(res.plant, feeder_of)[0]
    assert abs(head[1] - -80.0) <= cfg.guard_tol_kw


def test_voltage_guard_holds_its_heaters_through_a_spike_train(engine):
    n = engine.feeder.n_load_bus
    cfg = _config(engine, "voltage", guard_params=GuardParams(min_on_min=10))
    pv = np.array([1.0, 0.9] * 5 + [0.4] * 20)
    res = _run(engine, cfg, np.full(n, 2.0), pv, m=pv.size)
    g = res.plant.ewh_guard_on.astype(int)
    assert g[:10].any(axis=1).all()
    steps = np.diff(g, axis=0)
    assert not np.any(steps == 1)  # no heater switched on again after the first minute
    assert np.all((steps == -1).sum(axis=0) <= 1)  # each released once, after its minimum on-time
    assert not np.any(steps[:9] == -1)
    assert not g[-1].any()
    assert res.plant.shed_realtime_kw.sum() == 0.0
    assert np.all(res.plant.n_nodes_over_limit == 0)


def test_the_rows_of_the_guards():
    f = np.array([0, 0, 1, 1])
    rows = head_rows(f, 0.01)
    np.testing.assert_array_equal(rows.sens, [[1, 1, 0, 0], [0, 0, 1, 1], [1, 1, 1, 1]])  # transformer last
    np.testing.assert_array_equal(rows.act_below, [-0.01, -0.01, -0.01])
    # a feeder head 2 kW past its limit: its units give in proportion to their output
    shed = shed_rows(np.array([5.0, -2.0, 50.0]), rows, np.array([4.0, 4.0, 1.0, 3.0]))
    np.testing.assert_allclose(shed, [0.0, 0.0, 0.5, 1.5])
    # more than the feeder has: all of it, and nothing from the other feeder
    shed = shed_rows(np.array([5.0, -6.0, 50.0]), rows, np.array([4.0, 4.0, 1.0, 3.0]))
    np.testing.assert_allclose(shed, [0.0, 0.0, 1.0, 3.0])
    # the transformer 3 kW past its limit: every unit in proportion to its output
    shed = shed_rows(np.array([5.0, 5.0, -3.0]), rows, np.array([4.0, 4.0, 1.0, 3.0]))
    np.testing.assert_allclose(shed, [1.0, 1.0, 0.25, 0.75])
    # a rise, in kW at its own bus (R / R[k, k]): the most sensitive unit first, the next for the rest
    v = voltage_rows(np.array([[2.0, 1.0], [1.0, 1.0]]), 0.01)
    np.testing.assert_allclose(v.sens, [[1.0, 0.5], [1.0, 1.0], [1.0, 1.0]])
    shed = shed_rows(np.array([-1.5, 1.0, 50.0]), v, np.array([1.0, 5.0]))  # need 1.5 kW x 1.05
    np.testing.assert_allclose(shed, [1.0, (1.5 * 1.05 - 1.0) / 0.5])


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"guard_limit": "voltages"}, "guard_limit"),
        ({"guard_limit": "voltage"}, "v_sens_pu_per_kw"),
        ({"guard_limit": "voltage", "v_sens_pu_per_kw": -np.ones((20, 20))}, "v_sens_pu_per_kw"),
        ({"guard_limit": "feeder_heads", "p_min_head_kw": (-90.0,)}, "bus_feeder"),
        ({"guard_limit": "feeder_heads", "bus_feeder": np.repeat([0, 1], 10)}, "p_min_head_kw"),
    ],
)
def test_bad_guard_limits_name_the_field(engine, kw, field):
    n = engine.feeder.n_load_bus
    with pytest.raises(ValueError, match=field):
        PlantConfig(
            kwp_per_bus=np.full(n, 10.0),
            ewh_capacity_kwh=np.full(n, CAP_KWH),
            ewh_p_rated_kw=np.full(n, P_RATED_KW),
            ewh_groups=(np.arange(n),),
            pv_groups=(np.arange(n),),
            p_min_kw=P_MIN_KW,
            **kw,
        )
