"""The heater-first real-time guard on hand-built minutes of the reference feeder."""

import numpy as np
import pytest

from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.loop.guard import GuardParams, load_sensitivity, pick_order, switch_on
from plant_sim.loop.plant import PlantConfig, run_block

CAP_KWH = 10.3
P_RATED_KW = 4.5


@pytest.fixture(scope="module")
def engine():
    return PowerFlowEngine(load_reference_feeder())


def _config(engine, p_min_kw, guard_params=None):
    n = engine.feeder.n_load_bus
    return PlantConfig(
        kwp_per_bus=np.full(n, 10.0),
        ewh_capacity_kwh=np.full(n, CAP_KWH),
        ewh_p_rated_kw=np.full(n, P_RATED_KW),
        ewh_groups=tuple(np.array([i]) for i in range(n)),
        pv_groups=tuple(np.array([i]) for i in range(n)),
        p_min_kw=p_min_kw,
        guard_params=guard_params or GuardParams(),
        bus_distance_km=engine.feeder.path_length_km(),
    )


def _minute_inputs(n, m, pv_kw_per_kwp):
    p_load = np.full((m, n), 0.5)
    pv = np.full(m, pv_kw_per_kwp) if np.isscalar(pv_kw_per_kwp) else np.asarray(pv_kw_per_kwp, dtype=float)
    return p_load, 0.0 * p_load, pv, 0.0 * pv, np.zeros((m, n))


def _p_transformer_without_guard(engine, pv_kw_per_kwp):
    n = engine.feeder.n_load_bus
    p = np.full(n, 0.5) - pv_kw_per_kwp * 10.0
    return float(engine.run(p[None, :], keep_v=False).p_slack_kw[0])


def _run(engine, cfg, soc, pv, m=1, held=None):
    n = engine.feeder.n_load_bus
    p_load, q_load, pv_pu, pv_q, draw = _minute_inputs(n, m, pv)
    return run_block(
        cfg,
        engine,
        soc,
        p_load,
        q_load,
        pv_pu,
        pv_q,
        draw,
        np.zeros((m, n), dtype=bool),
        np.full((m, n), np.inf),
        guard_held_min=held,
    )


def test_heaters_absorb_the_spike_and_no_pv_is_shed(engine):
    n = engine.feeder.n_load_bus
    p0 = _p_transformer_without_guard(engine, 0.9)
    cfg = _config(engine, p_min_kw=p0 + 3.0)  # 3 kW too much backflow: one 4.5 kW heater covers it
    res = _run(engine, cfg, np.full(n, 5.0), 0.9)
    assert res.plant.shed_realtime_kw.sum() == 0.0
    assert res.plant.ewh_guard_on.sum() == 1
    # the farthest heater from the busbar is the one switched on
    assert int(np.flatnonzero(res.plant.ewh_guard_on[0])[0]) == int(np.argmax(engine.feeder.path_length_km()))
    assert res.plant.p_transformer_kw[0] >= cfg.p_min_kw
    np.testing.assert_allclose(res.plant.ewh_p_kw[0].sum(), P_RATED_KW)


def test_full_heaters_cannot_absorb_so_pv_is_shed_to_the_limit(engine):
    n = engine.feeder.n_load_bus
    p0 = _p_transformer_without_guard(engine, 0.9)
    cfg = _config(engine, p_min_kw=p0 + 3.0)
    res = _run(engine, cfg, np.full(n, CAP_KWH), 0.9)
    assert res.plant.ewh_guard_on.sum() == 0
    assert res.plant.ewh_p_kw.sum() == 0.0
    assert res.plant.shed_realtime_kw.sum() > 2.5  # about the 3 kW deficit (minus the losses it saves)
    assert abs(res.plant.p_transformer_kw[0] - cfg.p_min_kw) <= cfg.guard_tol_kw
    assert np.all(res.plant.soc_kwh <= CAP_KWH)


def test_two_heaters_with_room_then_pv_for_the_rest(engine):
    n = engine.feeder.n_load_bus
    p0 = _p_transformer_without_guard(engine, 0.9)
    cfg = _config(engine, p_min_kw=p0 + 20.0)  # 20 kW deficit, but only two tanks have room
    soc = np.full(n, CAP_KWH)
    soc[[3, 15]] = 2.0
    res = _run(engine, cfg, soc, 0.9)
    assert set(np.flatnonzero(res.plant.ewh_guard_on[0])) == {3, 15}
    shed = res.plant.shed_realtime_kw.sum()
    assert 20.0 - 2 * P_RATED_KW - 1.0 < shed < 20.0 - 2 * P_RATED_KW + 1.0
    assert abs(res.plant.p_transformer_kw[0] - cfg.p_min_kw) <= cfg.guard_tol_kw


def test_a_guard_heater_is_held_then_released_without_chatter(engine):
    n = engine.feeder.n_load_bus
    p0 = _p_transformer_without_guard(engine, 0.9)
    cfg = _config(engine, p_min_kw=p0 + 3.0, guard_params=GuardParams(min_on_min=10, release_margin_kw=4.5))
    # spikes every other minute for 10 minutes, then low PV for 20 minutes
    pv = np.array([0.9, 0.6] * 5 + [0.3] * 20)
    res = _run(engine, cfg, np.full(n, 2.0), pv, m=pv.size)
    on = res.plant.ewh_guard_on.any(axis=1)
    assert on[:10].all()  # held through the spikes (one switch-on, no off in between)
    changes = np.abs(np.diff(res.plant.ewh_guard_on.astype(int), axis=0)).sum()
    assert changes == 1  # switched off once, after the minimum on-time, when the surplus allowed it
    assert not on[-1]
    assert res.plant.shed_realtime_kw.sum() == 0.0


def test_the_hold_state_carries_over_to_the_next_block(engine):
    n = engine.feeder.n_load_bus
    p0 = _p_transformer_without_guard(engine, 0.9)
    cfg = _config(engine, p_min_kw=p0 + 3.0)
    first = _run(engine, cfg, np.full(n, 2.0), 0.9)
    assert first.guard_held_min.sum() == 1
    nxt = _run(engine, cfg, first.plant.soc_kwh[-1], 0.3, m=3, held=first.guard_held_min)
    # low PV now, but the heater is kept for its minimum on-time
    assert nxt.plant.ewh_guard_on.sum() == 3
    fresh = _run(engine, cfg, first.plant.soc_kwh[-1], 0.3, m=3)
    assert fresh.plant.ewh_guard_on.sum() == 0


def test_a_guard_heater_stops_when_its_tank_is_full(engine):
    n = engine.feeder.n_load_bus
    p0 = _p_transformer_without_guard(engine, 0.9)
    cfg = _config(engine, p_min_kw=p0 + 3.0)
    soc = np.full(n, CAP_KWH)
    soc[0] = CAP_KWH - 0.2  # room for 0.2 kWh: under 3 minutes at 4.5 kW
    res = _run(engine, cfg, soc, 0.9, m=6)
    assert np.all(res.plant.soc_kwh <= CAP_KWH + 1e-12)
    np.testing.assert_allclose(res.plant.ewh_p_kw[:, 0].sum() / 60.0, 0.2)
    assert res.plant.shed_realtime_kw[-1].sum() > 0  # once it is full, PV takes the rest
    assert res.plant.unmet_hot_water_kwh.sum() == 0.0


def test_pv_only_guard_sheds_instead(engine):
    n = engine.feeder.n_load_bus
    p0 = _p_transformer_without_guard(engine, 0.9)
    cfg = _config(engine, p_min_kw=p0 + 3.0, guard_params=GuardParams(heaters_first=False))
    res = _run(engine, cfg, np.full(n, 5.0), 0.9)
    assert res.plant.ewh_guard_on.sum() == 0
    assert res.plant.shed_realtime_kw.sum() > 2.5


def test_switch_on_covers_the_deficit_in_order():
    order = np.array([2, 0, 1])
    pick = switch_on(5.0, 1.0, np.array([True, True, True]), np.array([4.5, 4.5, 4.5]), order)
    assert pick.tolist() == [True, False, True]
    pick = switch_on(3.0, 1.0, np.array([True, True, False]), np.array([4.5, 4.5, 4.5]), order)
    assert pick.tolist() == [True, False, False]
    assert not switch_on(0.0, 1.0, np.ones(3, bool), np.full(3, 4.5), order).any()


def test_pick_order_and_sensitivity():
    soc, cap, dist = np.array([5.0, 1.0, 5.0]), np.full(3, 10.0), np.array([0.1, 0.2, 0.3])
    assert pick_order(soc, cap, dist, "farthest").tolist() == [2, 1, 0]
    assert pick_order(soc, cap, dist, "emptiest").tolist() == [1, 2, 0]
    k = load_sensitivity(np.array([-150.0, 100.0]), np.array([3.0, 2.0]))
    assert k[0] < 1.0 < k[1]


def test_guard_params_are_validated():
    with pytest.raises(ValueError, match="order"):
        GuardParams(order="random")
    with pytest.raises(ValueError, match="min_on_min"):
        GuardParams(min_on_min=0)
