"""Validation at the boundary: each bad input gets a problem+json with pointers and changes nothing."""

from __future__ import annotations

import pytest

from tests.api.conftest import at_hour, control_body, feeder_config

URL = "/v1/feeders/f1/control-requests"


def _issues(r) -> dict[str, str]:
    assert r.headers["content-type"].startswith("application/problem+json"), r.text
    return {e["pointer"]: e["detail"] for e in r.json()["errors"]}


def _nothing_stored(env) -> None:
    assert env.client.get("/v1/feeders/f1/plan", headers=env.h()).status_code == 404
    assert env.client.get("/v1/feeders/f1/commands", headers=env.h()).json()["total"] == 0


def test_nan_and_infinity_rejected(feeder):
    raw = control_body(8)
    text = (
        __import__("json")
        .dumps(raw)
        .replace('"p_transformer_measured_kw": 20.0', '"p_transformer_measured_kw": NaN')
    )
    r = feeder.client.post(URL, content=text, headers={**feeder.h(), "content-type": "application/json"})
    assert r.status_code == 422
    assert "finite" in _issues(r)["#/p_transformer_measured_kw"]
    text = (
        __import__("json")
        .dumps(raw)
        .replace('"p_load_forecast_kw": [15.0', '"p_load_forecast_kw": [Infinity')
    )
    r = feeder.client.post(URL, content=text, headers={**feeder.h(), "content-type": "application/json"})
    assert r.status_code == 422 and "#/p_load_forecast_kw/0" in _issues(r)
    _nothing_stored(feeder)


@pytest.mark.parametrize("delta, word", [(1, "past midnight"), (-1, "do not reach midnight")])
def test_wrong_horizon_length(feeder, delta, word):
    body = control_body(8)
    body["p_load_forecast_kw"] = [15.0] * (96 + delta)
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert r.status_code == 422
    assert word in _issues(r)["#/p_load_forecast_kw"]
    body = control_body(8)
    body["pv_forecasts"][1]["p_kw"] = body["pv_forecasts"][1]["p_kw"][:-3]
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert "#/pv_forecasts/1/p_kw" in _issues(r)
    _nothing_stored(feeder)


def test_not_a_full_hour_and_past_midnight(feeder):
    body = control_body(8)
    body["interval_start"] = at_hour(8).replace(minute=30).isoformat()
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert r.status_code == 422 and "full hour" in _issues(r)["#/interval_start"]
    # 23:00 with 7 steps runs past midnight
    body = control_body(23)
    body["p_load_forecast_kw"] = [1.0] * 7
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert "past midnight" in _issues(r)["#/p_load_forecast_kw"]
    # a full UTC hour that is not a full local hour of the feeder's zone (Asia/Kolkata, +05:30)
    cfg = feeder_config("f3") | {"timezone": "Asia/Kolkata"}
    assert feeder.client.post("/v1/feeders", json=cfg, headers=feeder.h()).status_code == 201
    r = feeder.client.post("/v1/feeders/f3/control-requests", json=control_body(8), headers=feeder.h())
    assert r.status_code == 422 and "full hour" in _issues(r)["#/interval_start"]
    _nothing_stored(feeder)


def test_timestamp_without_offset(feeder):
    body = control_body(8)
    body["interval_start"] = "2026-06-01T08:00:00"
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert r.status_code == 422 and "timezone" in _issues(r)["#/interval_start"].lower()
    r = feeder.client.get(
        "/v1/feeders/f1/commands", params={"start": "2026-06-01T08:00:00"}, headers=feeder.h()
    )
    assert r.status_code == 422 and "#/query/start" in _issues(r)
    _nothing_stored(feeder)


def test_negative_capacity_and_energy(feeder):
    cfg = feeder_config("f9")
    cfg["ewh_groups"][0]["soc_max_kwh"] = -1.0
    cfg["ewh_groups"][1]["draw_profile_kwh"][5] = -0.1
    r = feeder.client.post("/v1/feeders", json=cfg, headers=feeder.h())
    assert r.status_code == 422
    issues = _issues(r)
    assert "#/ewh_groups/0/soc_max_kwh" in issues and "#/ewh_groups/1/draw_profile_kwh/5" in issues
    body = control_body(8)
    body["ewh_states"][1]["soc_kwh"] = -2.0
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert "#/ewh_states/1/soc_kwh" in _issues(r)
    body = control_body(8, soc_kwh=31.0)  # above soc_max_kwh = 30
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert "exceeds" in _issues(r)["#/ewh_states/0/soc_kwh"]
    assert feeder.client.get("/v1/feeders/f9", headers=feeder.h()).status_code == 404
    _nothing_stored(feeder)


def test_p_min_not_below_p_max(feeder):
    cfg = feeder_config("f9") | {"p_min_kw": 100.0, "p_max_kw": 100.0}
    r = feeder.client.post("/v1/feeders", json=cfg, headers=feeder.h())
    assert r.status_code == 422 and "p_min_kw" in _issues(r)["#/p_max_kw"]
    new = {k: v for k, v in feeder_config().items() if k != "feeder_id"} | {"p_min_kw": 300.0}
    r = feeder.client.put("/v1/feeders/f1", json=new, headers=feeder.h())
    assert r.status_code == 422
    assert feeder.client.get("/v1/feeders/f1", headers=feeder.h()).json()["config_version"] == 1


def test_unknown_feeder_and_groups(feeder):
    r = feeder.client.post("/v1/feeders/nope/control-requests", json=control_body(8), headers=feeder.h())
    assert r.status_code == 404 and r.headers["content-type"].startswith("application/problem+json")
    body = control_body(8)
    body["ewh_states"][0]["group_id"] = "ewh-x"
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    issues = _issues(r)
    assert "unknown" in issues["#/ewh_states/0/group_id"] and "missing" in issues["#/ewh_states"]
    _nothing_stored(feeder)


def test_body_over_limit(feeder):
    big = control_body(8) | {"padding": "x" * 1_100_000}
    r = feeder.client.post(URL, json=big, headers=feeder.h())
    assert r.status_code == 413 and r.headers["content-type"].startswith("application/problem+json")
    _nothing_stored(feeder)


def test_unknown_fields_and_bad_json(feeder):
    r = feeder.client.post(URL, json=control_body(8) | {"surprise": 1}, headers=feeder.h())
    assert r.status_code == 422 and "#/surprise" in _issues(r)
    r = feeder.client.post(
        URL, content=b"{not json", headers={**feeder.h(), "content-type": "application/json"}
    )
    assert r.status_code == 400
    _nothing_stored(feeder)


def test_bad_input_then_good_input_for_the_same_hour(feeder):
    bad = control_body(8)
    bad["p_load_forecast_kw"] = [1.0]
    assert feeder.client.post(URL, json=bad, headers=feeder.h()).status_code == 422
    assert feeder.client.post(URL, json=control_body(8), headers=feeder.h()).status_code == 201


def test_bad_input_never_reaches_the_solver(feeder):
    from api.deps import get_solve_fn

    calls = []
    feeder.app.dependency_overrides[get_solve_fn] = lambda: lambda p, o: calls.append(p)
    bads = []
    b = control_body(8)
    b["p_load_forecast_kw"] = [1.0] * 3
    bads.append(b)
    b = control_body(8)
    b["ewh_states"][0]["soc_kwh"] = 99.0
    bads.append(b)
    b = control_body(8)
    b["interval_start"] = "2026-06-01T08:00:00"
    bads.append(b)
    for body in bads:
        assert feeder.client.post(URL, json=body, headers=feeder.h()).status_code == 422
    assert calls == []


def test_settings_validated_at_start_up(monkeypatch):
    from pydantic import ValidationError

    from api.settings import Settings

    monkeypatch.setenv("PVDR_DEADLINE_DEFAULT_S", "-1")
    with pytest.raises(ValidationError):
        Settings()
    monkeypatch.setenv("PVDR_DEADLINE_DEFAULT_S", "90")
    with pytest.raises(ValidationError, match="deadline_max_s"):
        Settings()
    monkeypatch.delenv("PVDR_DEADLINE_DEFAULT_S")
    monkeypatch.setenv("PVDR_SOLVER_EXECUTOR", "gpu")
    with pytest.raises(ValidationError):
        Settings()
