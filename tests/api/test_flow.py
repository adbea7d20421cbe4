"""End-to-end over the app in-process: register, prices, control requests, plan, audit log, idempotency."""

from __future__ import annotations

import pytest

from tests.api.conftest import BOTH_BACKENDS, DAY, at_hour, control_body


def test_control_request_answers_with_commands_plan_and_diagnostics(feeder):
    c, h = feeder.client, feeder.h(feeder.tokens["f1_write"])
    r = c.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=h)
    assert r.status_code == 201, r.text
    body = r.json()
    assert r.headers["x-request-id"]
    cmds = body["commands"]
    assert cmds["interval_period"]["duration"] == "PT1H"
    assert [e["group_id"] for e in cmds["ewh"]] == ["ewh-a", "ewh-b"]
    assert all(len(e["on"]) == 6 for e in cmds["ewh"])
    assert {p["control"] for p in cmds["pv"]} == {"ramp", "on_off"}
    plan = body["plan"]
    assert plan["start_step"] == 48 and plan["n_steps"] == 96
    assert plan["interval_period"]["duration"] == "PT16H"
    assert all(len(e["soc_kwh"]) == 97 for e in plan["ewh"])
    d = body["diagnostics"]
    assert d["decision_source"] == "optimal" and d["fallback_used"] is False
    assert d["objective_eur"] is not None and d["solve_time_s"] >= 0


def test_plan_and_commands_audit_log(feeder):
    c, h = feeder.client, feeder.h(feeder.tokens["f1_write"])
    assert c.get("/v1/feeders/f1/plan", headers=h).status_code == 404
    for hour in (8, 9):
        assert (
            c.post("/v1/feeders/f1/control-requests", json=control_body(hour), headers=h).status_code == 201
        )
    plan = c.get("/v1/feeders/f1/plan", headers=h).json()
    assert plan["start_step"] == 54
    # 2 hours x 6 steps x (2 EWH + 2 PV groups) = 48 commands
    page = c.get("/v1/feeders/f1/commands", params={"limit": 10}, headers=h).json()
    assert page["total"] == 48 and len(page["items"]) == 10 and page["next_offset"] == 10
    window = c.get(
        "/v1/feeders/f1/commands",
        params={"start": at_hour(9).isoformat(), "end": at_hour(10).isoformat(), "limit": 1000},
        headers=h,
    ).json()
    assert window["total"] == 24
    assert all(item["interval_period"]["duration"] == "PT10M" for item in window["items"])


@BOTH_BACKENDS
def test_repeat_returns_stored_answer_without_solving(feeder):
    calls = []
    from api.deps import get_solve_fn
    from tests.api.conftest import quick_solve

    def counting(problem, options):
        calls.append(1)
        return quick_solve(problem, options)

    feeder.app.dependency_overrides[get_solve_fn] = lambda: counting
    c, h = feeder.client, feeder.h(feeder.tokens["f1_write"])
    first = c.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=h)
    again = c.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=h)
    assert first.status_code == 201 and again.status_code == 200
    assert again.headers["Idempotent-Replayed"] == "true"
    assert again.json() == first.json()
    assert len(calls) == 1
    # a different deadline is the same request
    body = control_body(8) | {"deadline_s": 3.0}
    assert c.post("/v1/feeders/f1/control-requests", json=body, headers=h).status_code == 200
    assert len(calls) == 1


@BOTH_BACKENDS
def test_idempotency_key_and_conflicts(feeder):
    c, h = feeder.client, feeder.h(feeder.tokens["f1_write"])
    k = {**h, "Idempotency-Key": "abc-1"}
    assert c.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=k).status_code == 201
    # same key, other hour: conflicting repeat
    r = c.post("/v1/feeders/f1/control-requests", json=control_body(9), headers=k)
    assert r.status_code == 409 and r.headers["content-type"].startswith("application/problem+json")
    # same hour, different content
    r = c.post("/v1/feeders/f1/control-requests", json=control_body(8, soc_kwh=3.0), headers=h)
    assert r.status_code == 409
    assert c.post("/v1/feeders/f1/control-requests", json=control_body(10), headers=h).status_code == 201
    # older than the last answered hour
    r = c.post("/v1/feeders/f1/control-requests", json=control_body(9), headers=h)
    assert r.status_code == 409 and "older" in r.json()["detail"]
    # the next day's midnight is newer
    nxt = control_body(0, day=DAY.replace(day=2))
    r = c.post("/v1/feeders/f1/control-requests", json=nxt, headers=h)
    assert r.status_code == 201
    assert r.json()["diagnostics"]["decision_source"] == "safe_rule"  # no prices for 2 June
    assert r.json()["diagnostics"]["warnings"]


def test_on_before_follows_previous_commands(feeder):
    c, h = feeder.client, feeder.h(feeder.tokens["f1_write"])
    first = c.post("/v1/feeders/f1/control-requests", json=control_body(8, soc_kwh=0.0), headers=h).json()
    second = c.post("/v1/feeders/f1/control-requests", json=control_body(9, soc_kwh=5.0), headers=h).json()
    last = [e["on"][-1] for e in first["commands"]["ewh"]]
    assert [e["on_before"] for e in second["plan"]["ewh"]] == last


def test_feeder_update_and_list(feeder):
    c = feeder.client
    cfg = c.get("/v1/feeders/f1", headers=feeder.h()).json()
    assert cfg["config_version"] == 1
    new = {
        k: v for k, v in cfg.items() if k not in ("feeder_id", "config_version", "created_at", "updated_at")
    }
    new["p_min_kw"] = -80.0
    r = c.put("/v1/feeders/f1", json=new, headers=feeder.h(feeder.tokens["f1_write"]))
    assert r.status_code == 200 and r.json()["config_version"] == 2 and r.json()["p_min_kw"] == -80.0
    page = c.get("/v1/feeders", headers=feeder.h(feeder.tokens["f1_read"])).json()
    assert [f["feeder_id"] for f in page["items"]] == ["f1"] and page["total"] == 1
    assert c.get("/v1/feeders", headers=feeder.h()).json()["total"] == 2
    assert c.post("/v1/feeders", json=cfg | {"feeder_id": "f1"} | new, headers=feeder.h()).status_code in (
        409,
        422,
    )


def test_prices_roundtrip(feeder):
    r = feeder.client.get(
        f"/v1/feeders/f1/prices/{DAY.isoformat()}", headers=feeder.h(feeder.tokens["f1_read"])
    )
    assert r.status_code == 200 and len(r.json()["price_eur_per_mwh"]) == 24
    r = feeder.client.get("/v1/feeders/f1/prices/2027-01-01", headers=feeder.h())
    assert r.status_code == 404


def test_no_dr_objective_reaches_the_problem(feeder):
    from api.deps import get_solve_fn
    from tests.api.conftest import quick_solve

    seen = []

    def record(problem, options):
        seen.append(problem.ignore_grid)
        return quick_solve(problem, options)

    feeder.app.dependency_overrides[get_solve_fn] = lambda: record
    c, h = feeder.client, feeder.h()
    assert c.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=h).status_code == 201
    body = control_body(9) | {"objective": "no_dr"}
    assert c.post("/v1/feeders/f1/control-requests", json=body, headers=h).status_code == 201
    assert seen == [False, True]


def test_in_memory_database_is_shared_across_threads():
    from fastapi.testclient import TestClient

    from api.auth import create_api_key
    from api.client import ControllerClient
    from api.main import create_app
    from api.schemas import ControlRequestCreate, FeederCreate
    from api.settings import Settings
    from tests.api.conftest import PRICES, feeder_config, quick_solve

    app = create_app(Settings(database_url="sqlite://", solver_executor="thread", log_level="WARNING"))
    from api.deps import get_solve_fn

    app.dependency_overrides[get_solve_fn] = lambda: quick_solve
    _, token = create_api_key(app.state.service.factory, "admin", ["*"])
    with TestClient(app) as http:
        client = ControllerClient(http, token)
        assert (
            client.register_or_update_feeder(FeederCreate.model_validate(feeder_config())).config_version == 1
        )
        assert (
            client.register_or_update_feeder(FeederCreate.model_validate(feeder_config())).config_version == 2
        )
        client.put_prices("f1", DAY, PRICES)
        answer = client.control("f1", ControlRequestCreate.model_validate(control_body(8)))
        assert client.get_plan("f1") == answer.plan


@BOTH_BACKENDS
def test_concurrent_twins_store_one_answer(feeder):
    import threading
    import time

    from api.deps import get_solve_fn
    from tests.api.conftest import quick_solve

    def slow(problem, options):
        time.sleep(0.3)
        return quick_solve(problem, options)

    feeder.app.dependency_overrides[get_solve_fn] = lambda: slow
    out = []

    def send():
        out.append(
            feeder.client.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=feeder.h())
        )

    threads = [threading.Thread(target=send) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10.0)
    assert sorted(r.status_code for r in out) == [200, 201]
    assert out[0].json() == out[1].json()
    assert feeder.client.get("/v1/feeders/f1/commands", headers=feeder.h()).json()["total"] == 24


def test_real_solver_end_to_end(feeder):
    pytest.importorskip("controller.solve")
    from api.deps import get_solve_fn

    feeder.app.dependency_overrides.pop(get_solve_fn, None)
    c, h = feeder.client, feeder.h()
    for hour in (8, 9):
        r = c.post("/v1/feeders/f1/control-requests", json=control_body(hour, pv_peak_kw=150.0), headers=h)
        assert r.status_code == 201
        d = r.json()["diagnostics"]
        assert d["decision_source"] in ("optimal", "incumbent"), d
        plan = r.json()["plan"]
        assert min(plan["p_transformer_kw"]) >= -60.0 - 1e-3  # p_min_kw respected by the plan
