"""API keys over the API (`/v1/api-keys`): list, create, revoke; expiry and revocation end a key (401)."""

from __future__ import annotations

import datetime as dt

import pytest

from api import auth
from api.auth import ALL_FEEDERS, authenticate, create_api_key, parse_expiry
from api.db import ApiKeyRow

NOW = dt.datetime(2026, 12, 17, 1, 0, tzinfo=dt.UTC)


def _later(monkeypatch, delta: dt.timedelta) -> None:
    """Let the service's clock (as the key check reads it) run ``delta`` ahead."""
    real = auth.now_utc
    monkeypatch.setattr(auth, "now_utc", lambda: real() + delta)


def test_admin_lists_keys_without_tokens_or_digests(env):
    r = env.client.get("/v1/api-keys", headers=env.h())
    assert r.status_code == 200, r.text
    page = r.json()
    assert page["total"] == 4 and page["next_offset"] is None
    assert {k["scope"] for k in page["items"]} == {"admin", "write", "read"}
    assert set(page["items"][0]) == {
        "key_id",
        "scope",
        "feeders",
        "name",
        "created_at",
        "expires_at",
        "revoked",
        "revoked_at",
    }
    with env.app.state.service.factory() as session:
        digests = [row.secret_sha256 for row in session.query(ApiKeyRow).all()]
    secrets = [t.split("_", 2)[2] for t in [env.admin, *env.tokens.values()]]
    assert not any(x in r.text for x in digests + secrets)
    first = env.client.get("/v1/api-keys?limit=3", headers=env.h()).json()
    rest = env.client.get(f"/v1/api-keys?offset={first['next_offset']}", headers=env.h()).json()
    assert first["next_offset"] == 3 and rest["next_offset"] is None
    assert [k["key_id"] for k in first["items"] + rest["items"]] == [k["key_id"] for k in page["items"]]


def test_created_token_is_returned_once_and_works(env):
    r = env.client.post(
        "/v1/api-keys", json={"scope": "read", "feeders": ["f1"], "name": "ops"}, headers=env.h()
    )
    assert r.status_code == 201, r.text
    created = r.json()
    assert created["token"].startswith(f"pvdr_{created['key_id']}_")
    assert created["expires_at"] is None and created["revoked"] is False and created["name"] == "ops"
    assert env.client.get("/readyz", headers=env.h(created["token"])).status_code == 200
    listed = env.client.get("/v1/api-keys", headers=env.h()).json()["items"]
    assert created["key_id"] in {k["key_id"] for k in listed} and "token" not in listed[-1]


@pytest.mark.parametrize(
    ("body", "ptr"),
    [
        ({"scope": "root", "feeders": ["f1"]}, "#/scope"),
        ({"scope": "read", "feeders": []}, "#/feeders"),
        ({"scope": "read", "feeders": ["no spaces"]}, "#/feeders/0"),
        ({"scope": "read", "feeders": ["f1"], "expires_at": "2030-01-01T00:00:00"}, "#/expires_at"),
        ({"scope": "read", "feeders": ["f1"], "expires_at": "2020-01-01T00:00:00Z"}, "#/expires_at"),
        ({"scope": "read", "feeders": ["f1"], "token": "pvdr_mine_secret"}, "#/token"),
    ],
)
def test_bad_create_body_is_422_naming_the_field(env, body, ptr):
    r = env.client.post("/v1/api-keys", json=body, headers=env.h())
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert [e["pointer"] for e in r.json()["errors"]] == [ptr]
    assert env.client.get("/v1/api-keys", headers=env.h()).json()["total"] == 4


def test_revoked_key_gets_401_and_others_keep_working(env):
    victim = env.tokens["f1_read"]
    key_id = victim.split("_", 2)[1]
    assert env.client.get("/readyz", headers=env.h(victim)).status_code == 200
    r = env.client.post(f"/v1/api-keys/{key_id}/revoke", headers=env.h())
    assert r.status_code == 200, r.text
    revoked = r.json()
    assert revoked["revoked"] is True and revoked["revoked_at"] is not None
    r = env.client.get("/readyz", headers=env.h(victim))
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    for token in (env.admin, env.tokens["f1_write"], env.tokens["f2_write"]):
        assert env.client.get("/readyz", headers=env.h(token)).status_code == 200
    again = env.client.post(f"/v1/api-keys/{key_id}/revoke", headers=env.h())
    assert again.status_code == 200 and again.json()["revoked_at"] == revoked["revoked_at"]
    unknown = env.client.post("/v1/api-keys/0123456789abcdef/revoke", headers=env.h())
    assert unknown.status_code == 404 and unknown.headers["content-type"].startswith(
        "application/problem+json"
    )
    assert env.client.post("/v1/api-keys/not-hex/revoke", headers=env.h()).status_code == 422


def test_expired_key_gets_401_and_others_keep_working(env, monkeypatch):
    expires = (dt.datetime.now(dt.UTC) + dt.timedelta(hours=1)).isoformat()
    r = env.client.post(
        "/v1/api-keys", json={"scope": "read", "feeders": ["f1"], "expires_at": expires}, headers=env.h()
    )
    assert r.status_code == 201, r.text
    token = r.json()["token"]
    assert env.client.get("/readyz", headers=env.h(token)).status_code == 200
    _later(monkeypatch, dt.timedelta(hours=1, seconds=1))
    r = env.client.get("/readyz", headers=env.h(token))
    assert r.status_code == 401 and r.headers["content-type"].startswith("application/problem+json")
    for other in (env.admin, env.tokens["f1_read"]):
        assert env.client.get("/readyz", headers=env.h(other)).status_code == 200
    listed = {k["key_id"]: k for k in env.client.get("/v1/api-keys", headers=env.h()).json()["items"]}
    assert listed[token.split("_", 2)[1]]["revoked"] is False


def test_expiry_is_compared_in_utc(env):
    factory = env.app.state.service.factory
    plus5 = dt.timezone(dt.timedelta(hours=5))
    expires_at = dt.datetime(2030, 1, 1, 5, 0, tzinfo=plus5)  # 2030-01-01T00:00Z
    _, token = create_api_key(factory, "read", ["f1"], expires_at=expires_at)
    with factory() as session:
        assert authenticate(session, token, now=dt.datetime(2029, 12, 31, 23, 59, 59, tzinfo=dt.UTC))
        assert authenticate(session, token, now=dt.datetime(2030, 1, 1, 0, 0, 0, tzinfo=dt.UTC)) is None
        assert authenticate(session, token, now=dt.datetime(2030, 1, 1, 4, 59, tzinfo=plus5)) is not None
        row = session.get(ApiKeyRow, token.split("_", 2)[1])
        assert row is not None and row.expires_at == dt.datetime(2030, 1, 1, tzinfo=dt.UTC)
    listed = env.client.get("/v1/api-keys", headers=env.h()).json()["items"]
    assert listed[-1]["expires_at"] in ("2030-01-01T00:00:00Z", "2030-01-01T00:00:00+00:00")


def test_only_admins_manage_keys(env):
    c = env.client
    for token in (env.tokens["f1_write"], env.tokens["f1_read"]):
        assert c.get("/v1/api-keys", headers=env.h(token)).status_code == 403
        r = c.post("/v1/api-keys", json={"scope": "read", "feeders": ["f1"]}, headers=env.h(token))
        assert r.status_code == 403 and "scope" in r.json()["detail"]
        key_id = token.split("_", 2)[1]
        assert c.post(f"/v1/api-keys/{key_id}/revoke", headers=env.h(token)).status_code == 403
    for method, path in [
        ("GET", "/v1/api-keys"),
        ("POST", "/v1/api-keys"),
        ("POST", "/v1/api-keys/ab/revoke"),
    ]:
        r = c.request(method, path)
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer", path


def test_bound_admin_manages_only_keys_within_its_binding(env):
    c = env.client
    factory = env.app.state.service.factory
    own_id, bound = create_api_key(factory, "admin", ["f1", "f3"], "f1 admin")
    h = env.h(bound)
    listed = c.get("/v1/api-keys", headers=h).json()
    by_id = {t.split("_", 2)[1]: name for name, t in env.tokens.items()}
    assert sorted(by_id.get(k["key_id"], k["key_id"]) for k in listed["items"]) == sorted(
        ["f1_read", "f1_write", own_id]
    )
    assert listed["total"] == 3
    for feeders in (["f2"], ["f1", "f2"], [ALL_FEEDERS]):
        r = c.post("/v1/api-keys", json={"scope": "read", "feeders": feeders}, headers=h)
        assert r.status_code == 403 and r.headers["content-type"].startswith("application/problem+json")
    r = c.post("/v1/api-keys", json={"scope": "admin", "feeders": ["f3"]}, headers=h)
    assert r.status_code == 201 and r.json()["feeders"] == ["f3"]
    admin_id = env.admin.split("_", 2)[1]
    f2_id = env.tokens["f2_write"].split("_", 2)[1]
    for key_id in (admin_id, f2_id, "0123456789abcdef"):  # outside the binding or unknown: 403 alike
        assert c.post(f"/v1/api-keys/{key_id}/revoke", headers=h).status_code == 403, key_id
    assert c.get("/readyz", headers=env.h(env.tokens["f2_write"])).status_code == 200
    f1_read_id = env.tokens["f1_read"].split("_", 2)[1]
    assert c.post(f"/v1/api-keys/{f1_read_id}/revoke", headers=h).status_code == 200
    assert c.get("/readyz", headers=env.h(env.tokens["f1_read"])).status_code == 401


def test_parse_expiry():
    assert parse_expiry("30d", NOW) == NOW + dt.timedelta(days=30)
    assert parse_expiry("12h", NOW) == NOW + dt.timedelta(hours=12)
    assert parse_expiry("90m", NOW) == NOW + dt.timedelta(minutes=90)
    assert parse_expiry("2w", NOW) == NOW + dt.timedelta(weeks=2)
    assert parse_expiry("2027-01-01T02:00:00+02:00", NOW) == dt.datetime(2027, 1, 1, tzinfo=dt.UTC)
    assert parse_expiry("2027-01-01T00:00:00Z", NOW).tzinfo == dt.UTC
    for bad, words in [
        ("0d", "neither"),
        ("30", "neither"),
        ("-1d", "neither"),
        ("soon", "neither"),
        ("2027-01-01", "UTC offset"),
        ("2027-01-01T00:00:00", "UTC offset"),
        ("2026-12-17T00:59:59Z", "future"),
    ]:
        with pytest.raises(ValueError, match=words):
            parse_expiry(bad, NOW)
