"""The feeder-aware controller modes through the service: the registered network becomes the controller's
grid rows (feeder-head powers in kW, linearised voltage rises in p.u.), the plan holds them where the
transformer-only plan does not, and the rows agree with an independent computation from the network."""

from __future__ import annotations

import numpy as np
import pytest

from api import schemas as s
from api.convert.grid_rows import grid_rows
from api.convert.network import radial_network
from api.deps import get_solve_fn
from controller.linear_voltage import predict_rise_pu, safe_linearisation_pu, voltage_sensitivity
from controller.solve import solve
from tests.api.conftest import DAY, PRICES, control_body
from tests.api.test_network_config import networked

PV_A_KW = 55.0  # peak PV on feeder A (buses 1-3); feeder B (buses 4-6) has none


def _config(mode: str) -> dict:
    cfg = networked(mode)
    cfg["feeder_id"] = f"m-{mode}"
    cfg["network"]["lines"] = [{**ln, "r_ohm": 0.06, "x_ohm": 0.01} for ln in cfg["network"]["lines"]]
    return cfg


def _body(hour: int = 0) -> dict:
    body = control_body(hour, soc_kwh=6.0, pv_peak_kw=PV_A_KW)
    body["deadline_s"] = 30.0
    body["pv_forecasts"][1]["p_kw"] = [0.0] * len(body["pv_forecasts"][1]["p_kw"])
    return body


def _plan(env, mode: str) -> tuple[dict, dict]:
    """Register the feeder in ``mode``, answer hour 0 with the real solver, return (config, plan)."""
    env.app.dependency_overrides[get_solve_fn] = lambda: solve
    cfg = _config(mode)
    assert env.client.post("/v1/feeders", json=cfg, headers=env.h()).status_code == 201
    r = env.client.put(
        f"/v1/feeders/{cfg['feeder_id']}/prices/{DAY.isoformat()}",
        json={"price_eur_per_mwh": PRICES},
        headers=env.h(),
    )
    assert r.status_code in (200, 201), r.text
    r = env.client.post(f"/v1/feeders/{cfg['feeder_id']}/control-requests", json=_body(), headers=env.h())
    assert r.status_code == 201, r.text
    answer = r.json()
    assert answer["diagnostics"]["decision_source"] == "optimal", answer
    plan = env.client.get(f"/v1/feeders/{cfg['feeder_id']}/plan", headers=env.h()).json()
    return cfg, plan


def _head_a_kw(plan: dict, body: dict) -> np.ndarray:
    """Power into feeder A per step from the plan, computed from the placement by hand [kW]:
    half the passive load (six buses, equal shares), all of ewh-a, 80 % + 20 % of which sit on feeder A,
    and all of pv-r's delivered power."""
    load = np.asarray(body["p_load_forecast_kw"]) * 3 / 6
    ewh_a = 13.5 * np.asarray(plan["ewh"][0]["on"], dtype=float)
    pv_a = np.asarray(body["pv_forecasts"][0]["p_kw"]) - np.asarray(plan["pv"][0]["shed_kw"])
    return load + ewh_a - pv_a


def test_feeder_heads_mode_holds_the_exporting_feeders_limit(env):
    body = _body()
    _, plain = _plan(env, "transformer")
    cfg, aware = _plan(env, "feeder_heads")
    head_min = cfg["feeder_heads"][0]["p_min_kw"]
    # the transformer-only plan lets feeder A export beyond its own limit (the transformer sees -40 kW >= -60)
    assert _head_a_kw(plain, body).min() < head_min - 1.0
    assert plain["grid_limits"] == []
    # the feeder-aware plan holds it, by heating on feeder A (ewh-a) or shedding its PV
    head_a = _head_a_kw(aware, body)
    assert head_a.min() >= head_min - 1e-3
    limits = {g["name"]: g for g in aware["grid_limits"]}
    assert set(limits) == {"feeder head 1", "feeder head 4"}
    np.testing.assert_allclose(limits["feeder head 1"]["value"], head_a, atol=1e-3)
    # the two heads add up to the transformer (no losses in the rows)
    total = np.add(limits["feeder head 1"]["value"], limits["feeder head 4"]["value"])
    np.testing.assert_allclose(total, aware["p_transformer_kw"], atol=1e-3)
    assert limits["feeder head 1"]["lower"] == head_min


def test_voltage_mode_keeps_the_linear_rise_below_the_limit(env):
    body = _body()
    cfg, plain = _plan(env, "transformer")
    _, aware = _plan(env, "voltage")
    feeder = s.FeederCreate.model_validate(_config("voltage"))
    network = radial_network(feeder.network)
    v_lin = safe_linearisation_pu(1.0, feeder.v_rise_limit_pu)
    sens = voltage_sensitivity(network, v_lin_pu=v_lin)
    buses = [int(b) for b in network.injection_bus_ids]

    def rise(plan: dict) -> np.ndarray:
        """(N, n_nodes) rise from per-bus injections built by hand from the placement [p.u.]."""
        n = len(body["p_load_forecast_kw"])
        inj = np.zeros((n, len(buses)))
        inj -= np.asarray(body["p_load_forecast_kw"])[:, None] / len(buses)
        ewh_kw = [13.5 * np.asarray(e["on"], dtype=float) for e in plan["ewh"]]
        for j, group in enumerate(cfg["ewh_groups"]):
            for at in group["buses"]:
                inj[:, buses.index(at["bus_id"])] -= at["share"] * ewh_kw[j]
        for j, group in enumerate(cfg["pv_groups"]):
            delivered = np.asarray(body["pv_forecasts"][j]["p_kw"]) - np.asarray(plan["pv"][j]["shed_kw"])
            for at in group["buses"]:
                inj[:, buses.index(at["bus_id"])] += at["share"] * delivered
        return np.stack([predict_rise_pu(sens, row) for row in inj])

    upper = feeder.v_rise_limit_pu - feeder.v_margin_pu
    assert rise(plain).max() > upper + 1e-3  # the scenario needs the rows
    got = rise(aware)
    assert got.max() <= upper + 1e-5
    rows = {g["name"]: np.asarray(g["value"]) for g in aware["grid_limits"]}
    assert len(rows) == len(buses)
    for n, bus in enumerate(sens.node_ids):
        np.testing.assert_allclose(rows[f"bus {int(bus)} voltage"], got[:, n], atol=1e-5)


def test_no_dr_objective_ignores_the_grid_rows():
    feeder = s.FeederCreate.model_validate(_config("feeder_heads"))
    rows = grid_rows(feeder, np.full(10, 15.0))
    assert len(rows) == 2
    np.testing.assert_allclose(sum(r.constant for r in rows), 15.0)  # the load is split, none lost
    np.testing.assert_allclose(sum(r.coef_ewh_per_kw for r in rows), 1.0)
    np.testing.assert_allclose(sum(r.coef_pv_per_kw for r in rows), -1.0)
    transformer = s.FeederCreate.model_validate(_config("transformer"))
    assert grid_rows(transformer, np.full(10, 15.0)) == ()


@pytest.mark.parametrize("mode", ["feeder_heads", "voltage"])
def test_rows_follow_the_horizon(mode):
    feeder = s.FeederCreate.model_validate(_config(mode))
    for n in (1, 60, 144):
        rows = grid_rows(feeder, np.linspace(5.0, 20.0, n))
        assert all(r.constant.shape == (n,) for r in rows)
