"""Bad input is a 4xx problem naming the field: time range, strict types, physical bounds, error statuses."""

from __future__ import annotations

import json

import pytest

from api import schemas as s
from tests.api.conftest import DAY, control_body, feeder_config

URL = "/v1/feeders/f1/control-requests"
PROBLEM = "application/problem+json"


def _issues(r) -> dict[str, str]:
    assert r.headers["content-type"].startswith(PROBLEM), r.text
    return {e["pointer"]: e["detail"] for e in r.json()["errors"]}


def _nothing_stored(env) -> None:
    assert env.client.get("/v1/feeders/f1/plan", headers=env.h()).status_code == 404


# ------------------------------------------------------------------------------------------ error statuses
def test_unparseable_json_is_400(feeder):
    r = feeder.client.post(
        URL, content=b'{"interval_start": ', headers={**feeder.h(), "content-type": "application/json"}
    )
    assert r.status_code == 400 and r.headers["content-type"].startswith(PROBLEM)
    assert "not valid JSON" in r.json()["detail"]
    _nothing_stored(feeder)


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded", None])
def test_a_body_not_declared_as_json_is_415(feeder, content_type):
    headers = feeder.h() | ({"content-type": content_type} if content_type else {})
    r = feeder.client.post(URL, content=json.dumps(control_body(8)).encode(), headers=headers)
    assert r.status_code == 415 and r.headers["content-type"].startswith(PROBLEM), r.text
    assert "application/json" in r.json()["detail"]
    r = feeder.client.put(
        f"/v1/feeders/f1/prices/{DAY}", content=json.dumps({"price_eur_per_mwh": [1.0] * 24}), headers=headers
    )
    assert r.status_code == 415
    _nothing_stored(feeder)


def test_a_json_subtype_with_charset_is_json(feeder):
    headers = feeder.h() | {"content-type": "application/json; charset=utf-8"}
    r = feeder.client.post(URL, content=json.dumps(control_body(8)).encode(), headers=headers)
    assert r.status_code == 201, r.text


@pytest.mark.parametrize(
    "method, path, allowed",
    [
        ("DELETE", "/v1/feeders/f1", {"GET", "PUT"}),
        ("POST", "/v1/feeders/f1/prices/2026-06-01", {"GET", "PUT"}),
        ("DELETE", "/v1/feeders", {"GET", "POST"}),
        ("GET", "/v1/feeders/f1/control-requests", {"POST"}),
    ],
)
def test_405_lists_every_allowed_method(feeder, method, path, allowed):
    r = feeder.client.request(method, path, headers=feeder.h())
    assert r.status_code == 405 and r.headers["content-type"].startswith(PROBLEM)
    assert {m.strip() for m in r.headers["allow"].split(",")} == allowed


# ------------------------------------------------------------------------------------------ time range
@pytest.mark.parametrize(
    "start", ["9999-12-31T23:00:00-14:00", "0001-01-01T00:00:00+14:00", "1969-12-31T23:00:00Z"]
)
def test_interval_start_outside_the_time_range(feeder, start):
    body = control_body(8) | {"interval_start": start}
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert r.status_code == 422 and "1970-01-01" in _issues(r)["#/interval_start"]
    _nothing_stored(feeder)


@pytest.mark.parametrize(
    "name, value", [("start", "0001-01-01T00:00:00+14:00"), ("end", "9999-12-31T23:59:59-14:00")]
)
def test_command_log_query_outside_the_time_range(feeder, name, value):
    read = feeder.tokens["f1_read"]
    r = feeder.client.get("/v1/feeders/f1/commands", params={name: value}, headers=feeder.h(read))
    assert r.status_code == 422 and "2200-01-01" in _issues(r)[f"#/query/{name}"]


def test_the_time_range_is_in_the_contract(env):
    doc = env.client.get("/openapi.json").json()
    req = doc["components"]["schemas"]["ControlRequestCreate"]["properties"]["interval_start"]
    assert s.TIME_RANGE_TEXT in req["description"]
    params = {p["name"]: p for p in doc["paths"]["/v1/feeders/{feeder_id}/commands"]["get"]["parameters"]}
    assert s.TIME_RANGE_TEXT in params["start"]["description"]


# ------------------------------------------------------------------------------------------ strict types
@pytest.mark.parametrize(
    "field, value",
    [("p_max_kw", False), ("p_min_kw", True), ("c_sw_eur", "0.1"), ("c_shed_eur_per_kwh", True)],
)
def test_feeder_numbers_are_json_numbers(env, field, value):
    cfg = feeder_config("f9") | {field: value}
    r = env.client.post("/v1/feeders", json=cfg, headers=env.h())
    assert r.status_code == 422 and f"#/{field}" in _issues(r)
    assert env.client.get("/v1/feeders/f9", headers=env.h()).status_code == 404


def test_group_numbers_are_json_numbers(env):
    cfg = feeder_config("f9")
    cfg["ewh_groups"][0]["p_rated_kw"] = True
    cfg["ewh_groups"][1]["members"] = [1, True, 2.0]
    cfg["pv_groups"][0]["p_rated_kw"] = "60"
    r = env.client.post("/v1/feeders", json=cfg, headers=env.h())
    issues = _issues(r)
    assert r.status_code == 422
    assert {"#/ewh_groups/0/p_rated_kw", "#/ewh_groups/1/members/1", "#/ewh_groups/1/members/2"} <= set(
        issues
    )
    assert "#/pv_groups/0/p_rated_kw" in issues


def test_integers_are_accepted_where_floats_are_expected(env):
    cfg = feeder_config("f9") | {"p_min_kw": -60, "p_max_kw": 220, "c_sw_eur": 0}
    r = env.client.post("/v1/feeders", json=cfg, headers=env.h())
    assert r.status_code == 201, r.text
    assert r.json()["p_max_kw"] == 220.0


def test_control_request_numbers_and_timestamps(feeder):
    body = control_body(8)
    body["p_transformer_measured_kw"] = False
    body["ewh_states"][0]["soc_kwh"] = "12"
    body["p_load_forecast_kw"][2] = True
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    issues = _issues(r)
    assert r.status_code == 422
    assert {"#/p_transformer_measured_kw", "#/ewh_states/0/soc_kwh", "#/p_load_forecast_kw/2"} <= set(issues)
    hour_8 = int(s.ControlRequestCreate.model_validate(control_body(8)).interval_start.timestamp())
    for stamp in (hour_8, str(hour_8)):
        r = feeder.client.post(URL, json=control_body(8) | {"interval_start": stamp}, headers=feeder.h())
        assert r.status_code == 422 and "RFC 3339" in _issues(r)["#/interval_start"]
    _nothing_stored(feeder)


@pytest.mark.parametrize("value", ["0", "1780300800"])
def test_command_log_query_is_no_number(feeder, value):
    r = feeder.client.get("/v1/feeders/f1/commands", params={"start": value}, headers=feeder.h())
    assert r.status_code == 422 and "RFC 3339" in _issues(r)["#/query/start"]


@pytest.mark.parametrize("date", ["0", "20260601", "1780300800", "2026-06-01T00:00:00", "1969-12-31"])
def test_path_dates_are_iso_dates_in_range(feeder, date):
    url = f"/v1/feeders/f1/prices/{date}"
    r = feeder.client.get(url, headers=feeder.h())
    assert r.status_code == 422 and "#/path/date" in _issues(r)
    r = feeder.client.put(url, json={"price_eur_per_mwh": [40.0] * 24}, headers=feeder.h())
    assert r.status_code == 422 and "#/path/date" in _issues(r)
    assert (
        feeder.client.get(f"/v1/feeders/f1/prices/{DAY.isoformat()}", headers=feeder.h()).status_code == 200
    )


# ------------------------------------------------------------------------------------------ physical bounds
@pytest.mark.parametrize(
    "where, value",
    [
        (("p_max_kw",), 1e12),
        (("p_min_kw",), -1e300),
        (("c_shed_eur_per_kwh",), 1e3),
        (("c_sw_eur",), 1e9),
        (("ewh_groups", 0, "p_rated_kw"), 1e308),
        (("ewh_groups", 0, "soc_max_kwh"), 1e7),
        (("ewh_groups", 1, "soc_terminal_min_kwh"), 1e7),
        (("ewh_groups", 1, "draw_profile_kwh", 7), 1e7),
        (("ewh_groups", 0, "members", 0), 2**40),
        (("pv_groups", 1, "p_rated_kw"), 1e6),
    ],
)
def test_feeder_values_beyond_the_physical_bounds(env, where, value):
    cfg = feeder_config("f9")
    target = cfg
    for key in where[:-1]:
        target = target[key]
    target[where[-1]] = value
    r = env.client.post("/v1/feeders", json=cfg, headers=env.h())
    ptr = "#/" + "/".join(str(k) for k in where)
    assert r.status_code == 422 and ptr in _issues(r), r.text
    assert env.client.get("/v1/feeders/f9", headers=env.h()).status_code == 404


@pytest.mark.parametrize(
    "where, value",
    [
        (("p_load_forecast_kw", 0), 1e300),
        (("p_load_forecast_kw", 3), 1e12),
        (("p_transformer_measured_kw",), -2e5),
        (("pv_forecasts", 0, "p_kw", 10), 1e6),
        (("ewh_states", 1, "soc_kwh"), 1e7),
    ],
)
def test_control_values_beyond_the_physical_bounds(feeder, where, value):
    body = control_body(8)
    target = body
    for key in where[:-1]:
        target = target[key]
    target[where[-1]] = value
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    ptr = "#/" + "/".join(str(k) for k in where)
    assert r.status_code == 422 and ptr in _issues(r), r.text
    _nothing_stored(feeder)


def test_draw_forecasts_and_prices_beyond_the_bounds(feeder):
    body = control_body(8) | {"ewh_draw_forecasts": [{"group_id": "ewh-a", "draw_kwh": [1e7] * 96}]}
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    assert r.status_code == 422 and "#/ewh_draw_forecasts/0/draw_kwh/0" in _issues(r)
    prices = [40.0] * 23 + [1e6]
    r = feeder.client.put(
        f"/v1/feeders/f1/prices/{DAY}", json={"price_eur_per_mwh": prices}, headers=feeder.h()
    )
    assert r.status_code == 422 and "#/price_eur_per_mwh/23" in _issues(r)


def test_the_bounds_are_in_the_contract(env):
    comps = env.client.get("/openapi.json").json()["components"]["schemas"]

    def bounds(schema: dict) -> tuple[float | None, float | None]:
        schema = next((a for a in schema.get("anyOf", []) if a.get("type") == "number"), schema)
        schema = schema.get("items", schema)
        return schema.get("minimum", schema.get("exclusiveMinimum")), schema.get("maximum")

    feeder = comps["FeederCreate"]["properties"]
    assert bounds(feeder["p_max_kw"]) == (-s.P_ABS_MAX_KW, s.P_ABS_MAX_KW)
    assert bounds(feeder["c_shed_eur_per_kwh"]) == (0.0, s.C_SHED_MAX_EUR_PER_KWH)
    ewh = comps["EwhGroupConfig"]["properties"]
    assert bounds(ewh["p_rated_kw"]) == (0.0, s.P_ABS_MAX_KW)
    assert bounds(ewh["soc_max_kwh"]) == (0.0, s.E_MAX_KWH)
    assert bounds(ewh["draw_profile_kwh"]) == (0.0, s.E_MAX_KWH)
    assert bounds(ewh["members"]) == (0, s.MEMBER_MAX)
    req = comps["ControlRequestCreate"]["properties"]
    assert bounds(req["p_load_forecast_kw"]) == (0.0, s.P_ABS_MAX_KW)
    assert bounds(req["p_transformer_measured_kw"]) == (-s.P_ABS_MAX_KW, s.P_ABS_MAX_KW)
    assert bounds(comps["EwhState"]["properties"]["soc_kwh"]) == (0.0, s.E_MAX_KWH)
    prices = comps["PricesPut"]["properties"]["price_eur_per_mwh"]
    assert bounds(prices) == (s.PRICE_MIN_EUR_PER_MWH, s.PRICE_MAX_EUR_PER_MWH)


# ------------------------------------------------------------------------------------------ group ids
@pytest.mark.parametrize(
    "kind, index, expected", [("ewh_groups", 1, "ewh_groups/0"), ("pv_groups", 0, "ewh_groups/1")]
)
def test_a_repeated_group_id_names_its_field(env, kind, index, expected):
    cfg = feeder_config("f9")
    cfg[kind][index]["group_id"] = "ewh-a" if kind == "ewh_groups" else "ewh-b"
    r = env.client.post("/v1/feeders", json=cfg, headers=env.h())
    issues = _issues(r)
    assert r.status_code == 422 and f"#/{kind}" in issues and "#" not in issues
    assert f"{kind}/{index}" in issues[f"#/{kind}"] and expected in issues[f"#/{kind}"]


def test_a_repeated_pv_group_id_names_its_field(env):
    cfg = feeder_config("f9")
    cfg["pv_groups"][1]["group_id"] = "pv-r"
    r = env.client.post("/v1/feeders", json=cfg, headers=env.h())
    assert r.status_code == 422 and "pv_groups/1 repeats pv_groups/0" in _issues(r)["#/pv_groups"]


# ------------------------------------------------------------------------------------------ order of checks
def _misfit(hour: int) -> dict:
    """A request of ``hour`` that passes the schema but not the feeder (a horizon one step short)."""
    body = control_body(hour)
    body["p_load_forecast_kw"] = body["p_load_forecast_kw"][:-1]
    return body


def test_a_misfit_for_an_answered_hour_is_422_not_409(feeder):
    assert feeder.client.post(URL, json=control_body(8), headers=feeder.h()).status_code == 201
    r = feeder.client.post(URL, json=_misfit(8), headers=feeder.h())
    assert r.status_code == 422 and "#/p_load_forecast_kw" in _issues(r)
    key = {"Idempotency-Key": "k-9"}
    assert feeder.client.post(URL, json=control_body(9), headers=feeder.h() | key).status_code == 201
    r = feeder.client.post(URL, json=_misfit(10), headers=feeder.h() | key)
    assert r.status_code == 422 and "#/p_load_forecast_kw" in _issues(r)
    r = feeder.client.post(URL, json=_misfit(7), headers=feeder.h())  # older than the last answered hour
    assert r.status_code == 422 and "#/p_load_forecast_kw" in _issues(r)
    # a well-formed different body still conflicts, a repeat still replays
    assert feeder.client.post(URL, json=control_body(8, soc_kwh=11.0), headers=feeder.h()).status_code == 409
    assert feeder.client.post(URL, json=control_body(9), headers=feeder.h() | key).status_code == 200
