import dataclasses

import numpy as np
import pytest

from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.loop.plant import PlantConfig, PlantMinutes, run_block


@pytest.fixture(scope="module")
def engine():
    return PowerFlowEngine(load_reference_feeder())


def _config(n, p_min_kw=-150.0, guard=True, n_pv_groups=20):
    return PlantConfig(
        kwp_per_bus=np.full(n, 25.0),
        ewh_capacity_kwh=np.full(n, 10.3),
        ewh_p_rated_kw=np.full(n, 4.5),
        ewh_groups=tuple(np.array([i]) for i in range(n)),
        pv_groups=tuple(np.arange(n)[s::n_pv_groups] for s in range(n_pv_groups)),
        p_min_kw=p_min_kw,
        guard=guard,
    )


def _inputs(n, m=60, seed=1):
    rng = np.random.default_rng(seed)
    p_load = rng.uniform(0.2, 3.0, (m, n))
    q_load = 0.25 * p_load
    pv = np.linspace(0.5, 0.9, m)  # strong midday PV [kW/kWp]
    draw = np.full((m, n), 10.3 / 1440)
    return p_load, q_load, pv, 0.0 * pv, draw


def test_energy_balance_and_guard(engine):
    n = engine.feeder.n_load_bus
    cfg = _config(n)
    p_load, q_load, pv, pv_q, draw = _inputs(n)
    on = np.zeros((60, n), dtype=bool)
    on[:, ::2] = True
    res = run_block(
        cfg, engine, np.full(n, 5.0), p_load, q_load, pv, pv_q, draw, on, np.full((60, n), np.inf)
    )
    # transformer power = passive + EWH - PV fed in + losses, every minute
    balance = (p_load + res.plant.ewh_p_kw - res.plant.pv_kw).sum(axis=1) + res.plant.p_loss_kw
    np.testing.assert_allclose(balance, res.plant.p_transformer_kw, atol=1e-6)
    # the scenario needs the guard (25 kWp x 20 buses at up to 0.9 kW/kWp) and the guard holds p_min
    assert res.plant.shed_realtime_kw.sum() > 0
    assert np.all(res.plant.p_transformer_kw >= cfg.p_min_kw - cfg.guard_tol_kw - 1e-9)
    assert np.all(res.plant.shed_planned_kw == 0)
    # commanded heaters are on (none full within the hour); the guard switched on the others first
    assert np.array_equal(res.plant.ewh_on, on | res.plant.ewh_guard_on)
    assert not np.any(res.plant.ewh_guard_on & on)
    shed_minutes = res.plant.shed_realtime_kw.sum(axis=1) > 0
    assert np.all(res.plant.ewh_on[shed_minutes])  # PV was shed only with every heater on
    assert np.all(res.plant.soc_kwh >= 0) and np.all(res.plant.soc_kwh <= 10.3 + 1e-12)


def _unguarded_run(engine):
    """One hour of strong PV with every heater off and no planned limits, the guard off."""
    n = engine.feeder.n_load_bus
    p_load, q_load, pv, pv_q, draw = _inputs(n)
    return run_block(
        _config(n, guard=False),
        engine,
        np.full(n, 5.0),
        p_load,
        q_load,
        pv,
        pv_q,
        draw,
        np.zeros((60, n), dtype=bool),
        np.full((60, n), np.inf),
    )


def test_without_guard_backflow_passes_the_limit(engine):
    res = _unguarded_run(engine)
    assert res.plant.p_transformer_kw.min() < -150.0
    assert res.plant.shed_realtime_kw.sum() == 0


def test_planned_limits_apply_per_group(engine):
    n = engine.feeder.n_load_bus
    cfg = _config(n, p_min_kw=-1e6, n_pv_groups=2)  # two interleaved groups
    p_load, q_load, pv, pv_q, draw = _inputs(n)
    limit = np.full((60, 2), np.inf)
    limit[:, 0] = 0.0  # group 0 off
    limit[:, 1] = 100.0  # group 1 limited to 100 kW in all (10 members x 10 kW)
    one_ewh_group = PlantConfig(**{**cfg.__dict__, "ewh_groups": (np.arange(n),)})
    res = run_block(
        one_ewh_group, engine, np.full(n, 5.0), p_load, q_load, pv, pv_q, draw, np.zeros((60, 1), bool), limit
    )
    g0, g1 = cfg.pv_groups
    assert np.all(res.plant.pv_kw[:, g0] == 0)
    assert np.allclose(res.plant.pv_kw[:, g1], np.minimum(pv[:, None] * 25.0, 10.0))
    np.testing.assert_allclose(res.plant.shed_planned_kw + res.plant.pv_kw, res.plant.pv_avail_kw)


def test_violating_nodes_are_counted(engine):
    n = engine.feeder.n_load_bus
    res = _unguarded_run(engine)
    over = res.plant.n_nodes_over_limit
    assert over.max() > 0  # 500 kWp of PV at up to 0.9 kW/kWp breaks the 3 % rise
    assert np.array_equal(over > 0, res.plant.v_rise_max_pu > 0.03)
    assert np.all(over <= n)


def test_consecutive_blocks_concatenate_to_the_whole(engine):
    """Without the guard every minute depends only on the SoC it starts from: two half-hour blocks, each
    starting where the one before ended, joined by ``PlantMinutes.concatenate``, are the hour."""
    n = engine.feeder.n_load_bus
    cfg = _config(n, guard=False)
    p_load, q_load, pv, pv_q, draw = _inputs(n)
    on = np.zeros((60, n), dtype=bool)
    on[10:40, ::3] = True
    limit = np.full((60, n), np.inf)

    def block(rows: slice, soc: np.ndarray) -> PlantMinutes:
        args = (p_load[rows], q_load[rows], pv[rows], pv_q[rows], draw[rows], on[rows], limit[rows])
        return run_block(cfg, engine, soc, *args).plant

    whole = block(slice(0, 60), np.full(n, 5.0))
    first = block(slice(0, 30), np.full(n, 5.0))
    joined = PlantMinutes.concatenate([first, block(slice(30, 60), first.soc_kwh[-1])])
    assert joined.soc_kwh.shape == (61, n) and joined.p_transformer_kw.shape == (60,)
    for f in dataclasses.fields(PlantMinutes):
        got, want = getattr(joined, f.name), getattr(whole, f.name)
        assert got.shape == want.shape and got.dtype == want.dtype, f.name
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=f.name)
    with pytest.raises(ValueError, match="at least one block"):
        PlantMinutes.concatenate([])
