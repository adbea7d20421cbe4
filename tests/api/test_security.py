"""Bearer tokens: 401 without or with a bad token, 403 for scope or feeder, isolation, no secrets logged."""

from __future__ import annotations

import logging

from api.db import ApiKeyRow
from tests.api.conftest import BOTH_BACKENDS, control_body, feeder_config


def test_every_route_but_healthz_needs_a_token(feeder):
    c = feeder.client
    assert c.get("/healthz").status_code == 200
    for method, path in [
        ("GET", "/readyz"),
        ("GET", "/metrics"),
        ("GET", "/v1/feeders"),
        ("GET", "/v1/feeders/f1"),
        ("GET", "/v1/feeders/f1/plan"),
        ("GET", "/v1/feeders/f1/commands"),
        ("POST", "/v1/feeders/f1/control-requests"),
    ]:
        r = c.request(method, path)
        assert r.status_code == 401, (method, path)
        assert r.headers["www-authenticate"] == "Bearer"
        assert r.headers["content-type"].startswith("application/problem+json")
    for bad in ("Bearer nonsense", "Bearer pvdr_0000_xxxx", "Basic abc", feeder.admin):
        assert c.get("/v1/feeders", headers={"Authorization": bad}).status_code == 401


def test_wrong_secret_with_real_key_id_is_rejected(feeder):
    prefix, key_id, _ = feeder.admin.split("_", 2)
    forged = f"{prefix}_{key_id}_{'A' * 43}"
    assert feeder.client.get("/v1/feeders", headers={"Authorization": f"Bearer {forged}"}).status_code == 401


def test_scopes(feeder):
    c = feeder.client
    read = feeder.h(feeder.tokens["f1_read"])
    assert c.get("/v1/feeders/f1", headers=read).status_code == 200
    r = c.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=read)
    assert r.status_code == 403 and "scope" in r.json()["detail"]
    write = feeder.h(feeder.tokens["f1_write"])
    assert c.post("/v1/feeders", json=feeder_config("f7"), headers=write).status_code == 403


@BOTH_BACKENDS
def test_feeder_isolation(feeder):
    c = feeder.client
    f2 = feeder.h(feeder.tokens["f2_write"])
    for method, path in [
        ("GET", "/v1/feeders/f1"),
        ("GET", "/v1/feeders/f1/plan"),
        ("GET", "/v1/feeders/f1/commands"),
        ("GET", "/v1/feeders/f1/prices/2026-06-01"),
        ("GET", "/v1/feeders/does-not-exist"),
    ]:
        assert c.request(method, path, headers=f2).status_code == 403, path
    r = c.post("/v1/feeders/f1/control-requests", json=control_body(8), headers=f2)
    assert r.status_code == 403
    assert c.get("/v1/feeders/f1/commands", headers=feeder.h()).json()["total"] == 0
    assert [f["feeder_id"] for f in c.get("/v1/feeders", headers=f2).json()["items"]] == ["f2"]


def test_keys_stored_hashed_and_not_logged(feeder, caplog):
    with feeder.app.state.service.factory() as session:
        stored = [row.secret_sha256 for row in session.query(ApiKeyRow).all()]
    secret = feeder.admin.split("_", 2)[2]
    assert secret not in stored and all(len(d) == 64 for d in stored)
    logger = logging.getLogger("pvdr.api")
    logger.propagate = True
    try:
        with caplog.at_level(logging.INFO, logger="pvdr.api"):
            feeder.client.get("/v1/feeders", headers=feeder.h())
            feeder.client.get("/v1/feeders", headers={"Authorization": "Bearer pvdr_x_topsecret"})
    finally:
        logger.propagate = False
    text = caplog.text + " ".join(str(r.__dict__) for r in caplog.records)
    assert caplog.records and secret not in text and "topsecret" not in text
