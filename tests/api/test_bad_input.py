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
