"""The closed loop in the controller's feeder-aware modes: the plant registers its network and each
group's buses, the service plans with the rows, and the plant's invariants hold."""

from __future__ import annotations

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
