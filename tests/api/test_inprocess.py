"""The direct in-process client gives the HTTP path's answers, refusals and replays; the command log switch.

:class:`api.inprocess.DirectClient` (used by the reproduction) calls the service layer without HTTP. It
must answer exactly as :class:`api.client.ControllerClient` over the app does: same closed-loop results on
a real day, same error classes with the same JSON Pointers, same idempotent replays.
"""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from fastapi.testclient import TestClient

from api import errors
from api.inprocess import direct_client, in_process_client
from api.main import create_app
from api.schemas import ControlRequestCreate, FeederCreate
from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.inputs.reference_data import load_reference_year
from plant_sim.loop.closed_loop import ClosedLoop, Scenario
from plant_sim.loop.summary import summarise
from tests.api.conftest import DAY, PRICES, at_hour, control_body, feeder_config, make_settings

TIMING_KEYS = ("solve_seconds", "http_seconds", "powerflow_seconds", "wall_seconds")
#: Plant minutes compared between the two clients (with the commanded heater states).
RECORDED = ("ewh_p_kw", "pv_kw", "shed_planned_kw", "p_transformer_kw", "soc_kwh")


@pytest.mark.parametrize("mode", [pytest.param("mpc", marks=pytest.mark.slow), "perfect"])
def test_direct_client_gives_the_http_path_results(mode):
    """A sunny day at 70 % PV with shedding: every recorded array equal, summary equal."""
    year, feeder = load_reference_year(seed=0), load_reference_feeder()
    sc = Scenario(mode=mode, penetration=0.7, p_min_kw=-60.0, start_day=170, n_days=1, seed=1)
    with in_process_client() as c:
        via_http = ClosedLoop(year, feeder, sc, c).run()
    with direct_client() as c:
        direct = ClosedLoop(year, feeder, sc, c).run()
    a, b = summarise(via_http, feeder.has_ewh), summarise(direct, feeder.has_ewh)
    assert a["energy_shed_kwh"] > 0  # the day exercises the grid limits
    assert {k: v for k, v in a.items() if k not in TIMING_KEYS} == {
        k: v for k, v in b.items() if k not in TIMING_KEYS
    }
    np.testing.assert_array_equal(via_http.ewh_cmd, direct.ewh_cmd)
    for name in RECORDED:
        got, want = getattr(via_http.plant, name), getattr(direct.plant, name)
        np.testing.assert_array_equal(got, want, err_msg=name)


def test_direct_client_refuses_like_the_http_client():
    with direct_client() as c:
        with pytest.raises(errors.NotFoundError, match="not registered"):
            c.get_feeder("nope")
        f = FeederCreate.model_validate(feeder_config("f1"))
        assert c.register_or_update_feeder(f).config_version == 1
        assert c.register_or_update_feeder(f).config_version == 2  # exists: replaced
        with pytest.raises(errors.ConflictError):
            c.register_feeder(f)
        c.put_prices("f1", DAY, PRICES)
        body = control_body(8)
        body["p_load_forecast_kw"] = body["p_load_forecast_kw"][:-1]
        with pytest.raises(errors.InvalidRequestError) as info:
            c.control("f1", ControlRequestCreate.model_validate(body))
        assert info.value.status == 422
        assert [i.pointer for i in info.value.issues] == ["#/p_load_forecast_kw"]
        assert "do not reach midnight" in info.value.issues[0].detail


def test_direct_client_replays_a_repeated_hour_and_refuses_an_older_one():
    with direct_client() as c:
        c.register_feeder(FeederCreate.model_validate(feeder_config("f1")))
        c.put_prices("f1", DAY, PRICES)
        first = c.control("f1", ControlRequestCreate.model_validate(control_body(8)))
        assert not c.last_replayed
        again = c.control("f1", ControlRequestCreate.model_validate(control_body(8)))
        assert c.last_replayed and again.control_request_id == first.control_request_id
        assert c.get_plan("f1").control_request_id == first.control_request_id
        changed = control_body(8, soc_kwh=5.0)
        with pytest.raises(errors.ConflictError, match="different control request"):
            c.control("f1", ControlRequestCreate.model_validate(changed))
        c.control("f1", ControlRequestCreate.model_validate(control_body(9)))
        with pytest.raises(errors.ConflictError, match="older than the last answered hour"):
            c.control("f1", ControlRequestCreate.model_validate(control_body(7)), idempotency_key="k7")


@pytest.mark.parametrize("keep", [True, False])
def test_command_log_switch(tmp_path, keep):
    from api.auth import create_api_key

    app = create_app(make_settings(tmp_path, command_log=keep))
    _, token = create_api_key(app.state.service.factory, "admin", ["*"], "admin")
    h = {"Authorization": f"Bearer {token}"}
    with TestClient(app) as http:
        assert http.post("/v1/feeders", json=feeder_config("f1"), headers=h).status_code == 201
        http.put(f"/v1/feeders/f1/prices/{DAY.isoformat()}", json={"price_eur_per_mwh": PRICES}, headers=h)
        r = http.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=h)
        assert r.status_code == 201, r.text
        start = at_hour(8).astimezone(dt.UTC).isoformat()
        r = http.get("/v1/feeders/f1/commands", params={"start": start}, headers=h)
        if keep:
            assert r.status_code == 200 and r.json()["total"] == 6 * 4  # 2 EWH + 2 PV groups, 6 steps
        else:
            assert r.status_code == 404
            assert "keeps no command log" in r.json()["detail"]
        assert http.get("/v1/feeders/f1/plan", headers=h).status_code == 200  # the plan is kept either way


@pytest.mark.parametrize("nodes", [None, 7])
def test_the_work_limit_setting_reaches_every_solve(nodes):
    """``solver_mip_max_nodes`` is handed to the solver in the options of each request; unset, none."""
    from api.solver_runner import default_solve

    seen = []

    def recording_solve(problem, options):
        seen.append(options.mip_max_nodes)
        return default_solve(problem, options)

    with direct_client(**({} if nodes is None else {"solver_mip_max_nodes": nodes})) as c:
        c._solve_fn = recording_solve
        c.register_feeder(FeederCreate.model_validate(feeder_config("f1")))
        c.put_prices("f1", DAY, PRICES)
        for hour in (8, 9):
            answer = c.control("f1", ControlRequestCreate.model_validate(control_body(hour)))
            assert answer.diagnostics.decision_source in ("optimal", "incumbent")
    assert seen == [nodes, nodes]
