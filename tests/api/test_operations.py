"""Operations: bounded metrics, feeder creation within a key's binding, storage failures, 500s and logs."""

from __future__ import annotations

from api.auth import create_api_key
from tests.api.conftest import Env, feeder_config


def _series(env: Env) -> int:
    """Number of samples (series) on the app's metrics registry."""
    return sum(len(m.samples) for m in env.app.state.metrics.registry.collect())


def test_invented_methods_and_paths_add_no_series(env):
    c = env.client
    c.request("BREW", "/v1/feeders", headers=env.h())
    c.request("BREW", "/no/such/path/0", headers=env.h())
    c.get("/no/such/path/0", headers=env.h())
    before = _series(env)
    for i in range(50):
        assert c.request(f"M{i}X", "/v1/feeders", headers=env.h()).status_code == 405
        assert c.request(f"Q{i}", f"/no/such/path/{i}", headers=env.h()).status_code == 404
        assert c.get(f"/v1/nothing-{i}", headers=env.h()).status_code == 404
    assert _series(env) == before
    text = c.get("/metrics", headers=env.h()).text
    assert 'method="other",route="/v1/feeders",status="405"' in text
    assert 'method="other",route="unmatched",status="404"' in text
    assert "M7X" not in text and "BREW" not in text and "nothing-" not in text


def test_bound_admin_key_creates_only_its_feeders(feeder):
    c = feeder.client
    _, bound = create_api_key(feeder.app.state.service.factory, "admin", ["f3", "f9"], "bound admin")
    h = feeder.h(bound)
    r = c.post("/v1/feeders", json=feeder_config("f3"), headers=h)
    assert r.status_code == 201, r.text
    assert c.post("/v1/feeders", json=feeder_config("f3"), headers=h).status_code == 409
    for fid in ("f1", "f4"):  # f1 exists (another tenant's), f4 does not: the same answer
        r = c.post("/v1/feeders", json=feeder_config(fid), headers=h)
        assert r.status_code == 403, r.text
        assert r.json()["detail"] == f"this token is not bound to feeder {fid!r}"
    ids = [f["feeder_id"] for f in c.get("/v1/feeders", headers=feeder.h()).json()["items"]]
    assert ids == ["f1", "f2", "f3"]
