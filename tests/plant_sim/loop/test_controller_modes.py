"""The closed loop in the controller's feeder-aware modes: the plant registers its network and each
group's buses, the service plans with the rows, and the plant's invariants hold."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from api.inprocess import in_process_client
from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.grid.network_model import network_from_feeder
from plant_sim.inputs.reference_data import load_reference_year
from plant_sim.loop.closed_loop import ClosedLoop, Scenario
from plant_sim.loop.invariants import invariants_report
from plant_sim.loop.registration import feeder_head_limits, head_buses

SUMMER_DAY = 170
JULY_FIRST = 181  # 2015-07-01: one-minute PV spikes over the plan's 10-minute means


@pytest.fixture(scope="module")
def year():
    return load_reference_year(seed=0)


@pytest.fixture(scope="module")
def feeder():
    return load_reference_feeder()


def _scenario(mode: str, **kw: object) -> Scenario:
    base: dict[str, object] = {
        "mode": "perfect",
        "penetration": 0.7,
        "p_min_kw": -140.0,
        "start_day": SUMMER_DAY,
        "n_days": 1,
        "controller_mode": mode,
        "feeder_id": f"modes-{mode.replace('_', '-')}",
    }
    base.update(kw)
    return Scenario(**base)  # type: ignore[arg-type]


def test_registration_of_the_voltage_mode_places_every_unit(year, feeder):
    with in_process_client() as c:
        loop = ClosedLoop(year, feeder, _scenario("voltage"), c)
        cfg = loop.feeder_config()
        assert cfg.controller_mode == "voltage" and cfg.network is not None
        assert sum(b.load_share for b in cfg.network.buses) == pytest.approx(1.0)
        assert cfg.network.v_source_pu == pytest.approx(feeder.v_slack_pu)
        for g, members in zip(cfg.ewh_groups, loop.ewh_groups, strict=True):
            assert [b.bus_id for b in g.buses] == [int(feeder.load_bus_ids[m]) for m in members]
            assert sum(b.share for b in g.buses) == pytest.approx(1.0)
        c.register_or_update_feeder(cfg)  # the service accepts it as is
        assert c.get_feeder(cfg.feeder_id).controller_mode == "voltage"


def test_the_transformer_mode_registers_no_network(year, feeder):
    with in_process_client() as c:
        cfg = ClosedLoop(year, feeder, _scenario("transformer"), c).feeder_config()
    assert cfg.network is None and cfg.feeder_heads == [] and all(not g.buses for g in cfg.ewh_groups)


def test_feeder_head_limits_name_every_head(feeder):
    heads = head_buses(feeder)
    assert len(heads) == network_from_feeder(feeder).n_feeder == 2
    got = feeder_head_limits(feeder, [-80.0, -90.0], 220.0)
    assert [(h.head_bus, h.p_min_kw) for h in got] == [(heads[0], -80.0), (heads[1], -90.0)]
    with pytest.raises(ValueError, match="2 outgoing feeders"):
        feeder_head_limits(feeder, [-80.0], 220.0)
    with pytest.raises(ValueError, match="p_min_head_kw"):
        _scenario("feeder_heads")


@pytest.mark.parametrize(
    ("mode", "extra"), [("voltage", {}), ("feeder_heads", {"p_min_head_kw": (-75.0, -75.0)})]
)
def test_a_summer_day_in_each_feeder_aware_mode(year, feeder, mode, extra):
    sc = _scenario(mode, **extra)
    with in_process_client() as c:
        res = ClosedLoop(year, feeder, sc, c).run()
        plan = c.get_plan(sc.feeder_id)
    assert res.decision_sources.get("optimal", 0) >= 1 and res.missed_hours == 0
    report = invariants_report(res, feeder.has_ewh)
    assert report["all_hold"], report
    # the plan carries the mode's rows: one per bus but the slack, or one per feeder head
    n_rows = feeder.n_load_bus if mode == "voltage" else 2
    assert len(plan.grid_limits) == n_rows
    values = np.array([g.value for g in plan.grid_limits])
    upper = np.array([np.inf if g.upper is None else g.upper for g in plan.grid_limits])
    lower = np.array([-np.inf if g.lower is None else g.lower for g in plan.grid_limits])
    # soft rows: the optimum holds them (shedding costs less than a violation)
    assert np.all(values <= upper[:, None] + 1e-6) and np.all(values >= lower[:, None] - 1e-6)


@pytest.mark.parametrize(
    ("mode", "extra", "limit"),
    [
        ("transformer", {}, "transformer"),
        ("voltage", {}, "voltage"),
        ("feeder_heads", {"p_min_head_kw": (-75.0, -75.0)}, "feeder_heads"),
        ("voltage", {"guard_limit": "transformer"}, "transformer"),
        ("transformer", {"guard_limit": "voltage"}, "voltage"),
    ],
)
def test_the_guard_limit_follows_the_controller_mode_unless_given(mode, extra, limit):
    assert _scenario(mode, **extra).guard_limit == limit


def test_bad_guard_limits_are_named():
    with pytest.raises(ValueError, match="guard_limit must be one of"):
        _scenario("transformer", guard_limit="node_voltage")
    with pytest.raises(ValueError, match="guard_limit feeder_heads needs p_min_head_kw"):
        _scenario("transformer", guard_limit="feeder_heads")


def test_the_plant_gets_the_guard_limit_of_its_scenario(year, feeder):
    with in_process_client() as c:
        volt = ClosedLoop(year, feeder, _scenario("voltage"), c).config
        heads = ClosedLoop(year, feeder, _scenario("feeder_heads", p_min_head_kw=(-75.0, -70.0)), c).config
        plain = ClosedLoop(year, feeder, _scenario("transformer"), c).config
    assert volt.guard_limit == "voltage" and volt.v_sens_pu_per_kw is not None
    assert volt.v_sens_pu_per_kw.shape == (feeder.n_load_bus, feeder.n_load_bus)
    assert heads.guard_limit == "feeder_heads" and heads.p_min_head_kw == (-75.0, -70.0)
    assert heads.bus_feeder is not None and set(heads.bus_feeder.tolist()) == {0, 1}
    assert plain.guard_limit == "transformer" and plain.v_sens_pu_per_kw is None and plain.bus_feeder is None


@pytest.mark.slow
def test_the_voltage_guard_keeps_a_summer_day_within_the_rise(year, feeder):
    """At the transformer's rating the plan alone leaves one-minute spikes over 3 % (2015-07-01); the
    voltage guard takes them, and keeps the transformer's limit too."""
    runs = {}
    for limit in ("transformer", "voltage"):
        sc = _scenario(
            "voltage", p_min_kw=-219.0, guard_limit=limit, feeder_id=f"guard-{limit}", start_day=JULY_FIRST
        )
        with in_process_client() as c:
            runs[limit] = ClosedLoop(year, feeder, sc, c).run()
    assert (runs["transformer"].plant.v_rise_max_pu > 0.03).sum() > 0
    res = runs["voltage"]
    assert (res.plant.v_rise_max_pu > 0.03).sum() == 0
    assert np.all(res.plant.p_transformer_kw >= -219.0 - 0.01 - 1e-6)
    report = invariants_report(res, feeder.has_ewh)
    assert report["all_hold"], report
    assert res.plant.ewh_guard_on.any()
    # a minute pushed over the rise: the invariant sees it
    broken = dataclasses.replace(
        res, plant=dataclasses.replace(res.plant, n_nodes_over_limit=res.plant.n_nodes_over_limit + 1)
    )
    assert not invariants_report(broken, feeder.has_ewh)["guard_limit_held"]["ok"]


def test_the_feeder_head_guard_keeps_each_head_within_its_limit(year, feeder):
    sc = _scenario("feeder_heads", p_min_head_kw=(-75.0, -75.0))
    with in_process_client() as c:
        res = ClosedLoop(year, feeder, sc, c).run()
    assert res.bus_feeder is not None
    p_net = res.p_load_kw + res.plant.ewh_p_kw - res.plant.pv_kw
    heads = np.stack([p_net[:, res.bus_feeder == f].sum(axis=1) for f in (0, 1)], axis=1)
    assert np.all(heads >= -75.0 - 0.01 - 1e-6)
    report = invariants_report(res, feeder.has_ewh)
    assert report["all_hold"], report
    # PV shed by the guard on feeder B in a minute where a heater of B was left off with room
    b = np.flatnonzero(res.bus_feeder == 1)
    off = ~(res.ewh_cmd | res.plant.ewh_guard_on) & (res.plant.soc_kwh[:-1] < res.soc_max_kwh[None, :] - 1e-6)
    off &= res.ewh_p_rated_kw[None, :] > 0
    t = int(np.flatnonzero(off[:, b].any(axis=1) & (res.plant.pv_kw[:, b].sum(axis=1) > 1.0))[0])
    j = int(b[np.argmax(res.plant.pv_kw[t, b])])
    shed, pv = res.plant.shed_realtime_kw.copy(), res.plant.pv_kw.copy()
    shed[t, j] += 0.5
    pv[t, j] -= 0.5
    broken = dataclasses.replace(res, plant=dataclasses.replace(res.plant, shed_realtime_kw=shed, pv_kw=pv))
    assert not invariants_report(broken, feeder.has_ewh)["guard_heaters_first"]["ok"]
