"""The OpenAPI contract: the committed api/openapi.json is the app's schema, and both sides keep to it."""

from __future__ import annotations

import datetime as dt
import json

import httpx
import pytest

from api.client import ControllerClient
from api.errors import (
    ConflictError,
    InvalidRequestError,
    NotFoundError,
    PermissionDeniedError,
    ServerError,
)
from api.main import openapi_document
from api.schemas import ControlRequestCreate, FeederCreate, FeederUpdate, PricesPut, unused_fields
from tests.api import contract
from tests.api.conftest import DAY, PRICES, at_hour, control_body, feeder_config


def test_committed_openapi_matches_the_app():
    assert contract.OPENAPI_PATH.read_text() == openapi_document(), (
        "api/openapi.json is stale: run `pvdr openapi` and review the diff"
    )


@pytest.fixture
def checked(env):
    """``env.client`` with every request and response validated against api/openapi.json."""
    seen = {"requests": 0, "responses": 0}

    def on_request(request: httpx.Request) -> None:
        contract.check_request(request)
        seen["requests"] += 1

    def on_response(response: httpx.Response) -> None:
        response.read()
        contract.check_response(response)
        seen["responses"] += 1

    env.client.event_hooks = {"request": [on_request], "response": [on_response]}
    yield env, seen
    env.client.event_hooks = {"request": [], "response": []}


def test_typed_client_end_to_end_within_the_contract(checked):
    env, seen = checked
    admin = ControllerClient(env.client, env.admin)
    f1 = ControllerClient(env.client, env.tokens["f1_write"])
    pub = admin.register_feeder(FeederCreate.model_validate(feeder_config("f1")))
    assert pub.config_version == 1
    f1.put_prices("f1", DAY, PRICES)
    assert f1.get_prices("f1", DAY).price_eur_per_mwh == PRICES
    ans = f1.control("f1", ControlRequestCreate.model_validate(control_body(8)))
    assert not f1.last_replayed and ans.plan.start_step == 48
    again = f1.control("f1", ControlRequestCreate.model_validate(control_body(8)))
    assert f1.last_replayed and again == ans
    f1.control("f1", ControlRequestCreate.model_validate(control_body(9)))
    assert f1.get_plan("f1").start_step == 54
    cmds = list(f1.iter_commands("f1", start=at_hour(8), end=at_hour(10), page_size=7))
    assert len(cmds) == 48 and len({c.command_id for c in cmds}) == 48
    assert f1.list_feeders().total == 1
    upd = FeederUpdate.model_validate({k: v for k, v in feeder_config().items() if k != "feeder_id"})
    assert f1.update_feeder("f1", upd).config_version == 2
    assert f1.get_feeder("f1").config_version == 2
    assert f1.healthy()
    with pytest.raises(ConflictError):
        f1.control("f1", ControlRequestCreate.model_validate(control_body(7)))
    with pytest.raises(PermissionDeniedError):
        f1.get_plan("f2")
    with pytest.raises(NotFoundError):
        admin.get_plan("f2")
    bad = control_body(10)
    bad["p_load_forecast_kw"] = [1.0] * 5
    with pytest.raises(InvalidRequestError) as err:
        f1.control("f1", ControlRequestCreate.model_validate(bad))
    assert err.value.issues[0].pointer == "#/p_load_forecast_kw"
    assert seen["requests"] >= 15 and seen["responses"] == seen["requests"]


def test_pv_peak_and_spike_margin_within_the_contract(checked):
    env, seen = checked
    admin = ControllerClient(env.client, env.admin)
    f1 = ControllerClient(env.client, env.tokens["f1_write"])
    cfg = FeederCreate.model_validate(feeder_config("f1") | {"pv_spike_margin_kw_per_kwp": 0.12})
    assert admin.register_feeder(cfg).pv_spike_margin_kw_per_kwp == 0.12
    f1.put_prices("f1", DAY, PRICES)
    body = control_body(8)
    body["pv_forecasts"][0]["p_peak_kw"] = [
        min(x + 3.0 * (x > 0), 60.0) for x in body["pv_forecasts"][0]["p_kw"]
    ]
    ans = f1.control("f1", ControlRequestCreate.model_validate(body))
    assert ans.plan.start_step == 48
    bad = control_body(9)
    bad["pv_forecasts"][1]["p_peak_kw"] = [0.0] * 90
    with pytest.raises(InvalidRequestError) as err:
        f1.control("f1", ControlRequestCreate.model_validate(bad))
    assert err.value.issues[0].pointer.startswith("#/pv_forecasts/1/p_peak_kw")
    assert seen["requests"] >= 4 and seen["responses"] == seen["requests"]


def test_client_retries_connection_errors_then_wraps_them():
    attempts = []

    def handler(request: httpx.Request) -> httpx.Response:
        attempts.append(request)
        if len(attempts) < 3:
            raise httpx.ConnectError("refused", request=request)
        return httpx.Response(200, json={"status": "ok"})

    http = httpx.Client(transport=httpx.MockTransport(handler), base_url="http://svc")
    client = ControllerClient(http, "t", retries=3, backoff_s=0.001)
    assert client._request("GET", "/healthz").status_code == 200 and len(attempts) == 3

    from api.errors import ControllerClientError, TransportError

    def always(request):
        raise httpx.ConnectError("refused", request=request)

    client = ControllerClient(
        httpx.Client(transport=httpx.MockTransport(always), base_url="http://svc"),
        "t",
        retries=2,
        backoff_s=0.001,
    )
    with pytest.raises(TransportError) as err:
        client.get_plan("f1")
    assert isinstance(err.value, ControllerClientError)


def test_client_rejects_off_contract_answers():
    from api.errors import ResponseFormatError

    def handler(request):
        if request.url.path.endswith("/plan"):
            return httpx.Response(200, json={"unexpected": True})
        return httpx.Response(503, json={"title": "Service Unavailable", "status": 503})

    client = ControllerClient(
        httpx.Client(transport=httpx.MockTransport(handler), base_url="http://svc"), "t"
    )
    with pytest.raises(ResponseFormatError):
        client.get_plan("f1")
    with pytest.raises(ServerError) as err:
        client.get_feeder("f1")
    assert err.value.status == 503


def test_client_sends_rfc3339_with_offsets():
    sent = []

    def handler(request):
        sent.append(request)
        return httpx.Response(
            200, json={"items": [], "total": 0, "limit": 100, "offset": 0, "next_offset": None}
        )

    client = ControllerClient(
        httpx.Client(transport=httpx.MockTransport(handler), base_url="http://svc"), "t"
    )
    client.list_commands("f1", start=dt.datetime(2026, 6, 1, 8, tzinfo=dt.UTC))
    assert sent[0].url.params["start"] == "2026-06-01T08:00:00+00:00"
    contract.check_request(sent[0])


def test_client_bodies_are_the_json_documents_of_the_models():
    """The client encodes bodies with pydantic: each is the document ``model_dump(mode="json")`` gives."""
    sent: list[httpx.Request] = []

    def handler(request):
        sent.append(request)
        return httpx.Response(500, json={"title": "stop here", "status": 500})

    client = ControllerClient(
        httpx.Client(transport=httpx.MockTransport(handler), base_url="http://svc"), "t", retries=0
    )
    feeder = FeederCreate.model_validate(feeder_config("f1"))
    request = ControlRequestCreate.model_validate(control_body(8))
    for call in (
        lambda: client.register_feeder(feeder),
        lambda: client.put_prices("f1", DAY, PRICES),
        lambda: client.control("f1", request),
    ):
        with pytest.raises(ServerError):
            call()
    expected = [
        feeder.model_dump(mode="json"),
        PricesPut(price_eur_per_mwh=PRICES).model_dump(mode="json"),
        request.model_dump(mode="json", exclude_none=True, exclude=unused_fields(request)),
    ]
    assert [json.loads(r.content) for r in sent] == expected
    assert all(r.headers["content-type"] == "application/json" for r in sent)
    for r in sent:
        contract.check_request(r)


def test_api_key_routes_within_the_contract(checked):
    env, seen = checked
    c, h = env.client, env.h()
    created = c.post(
        "/v1/api-keys",
        json={"scope": "write", "feeders": ["f1"], "name": "ops", "expires_at": "2100-01-01T00:00:00Z"},
        headers=h,
    )
    assert created.status_code == 201
    assert c.get("/v1/api-keys", params={"limit": 2}, headers=h).json()["next_offset"] == 2
    key_id = created.json()["key_id"]
    assert c.post(f"/v1/api-keys/{key_id}/revoke", headers=h).json()["revoked"] is True
    assert c.post("/v1/api-keys/0123456789abcdef/revoke", headers=h).status_code == 404
    bound = env.h(env.tokens["f1_write"])
    assert c.get("/v1/api-keys", headers=bound).status_code == 403
    assert seen["responses"] == seen["requests"] == 5
