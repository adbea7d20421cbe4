"""What api/openapi.json tells a client: every operation described with its scope and error causes,
every example valid and accepted, the documented scopes the enforced ones, the rules in the schema."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from api.auth import SCOPES, create_api_key
from api.deps import get_solve_fn
from tests.api import contract
from tests.api.doc_client import DocumentClient


def _examples(node: Any, where: str = "#") -> Iterator[tuple[str, Any, dict]]:
    """``(where, example, schema)`` of every example in the document: schema ``examples`` lists, media
    type and parameter ``example`` and ``examples`` maps."""
    if isinstance(node, dict):
        if isinstance(node.get("examples"), list):
            for i, ex in enumerate(node["examples"]):
                yield f"{where}/examples/{i}", ex, node
        if "schema" in node and "example" in node:
            yield f"{where}/example", node["example"], node["schema"]
        if "schema" in node and isinstance(node.get("examples"), dict):
            for name, ex in node["examples"].items():
                yield f"{where}/examples/{name}", ex["value"], node["schema"]
        for key, sub in node.items():
            yield from _examples(sub, f"{where}/{key}")
    elif isinstance(node, list):
        for i, sub in enumerate(node):
            yield from _examples(sub, f"{where}/{i}")


def _operations() -> Iterator[tuple[str, str, dict]]:
    for path, item in contract.document()["paths"].items():
        for method, op in item.items():
            yield method, path, op


def test_every_example_in_the_document_is_valid():
    found = list(_examples(contract.document()))
    assert len(found) >= 20
    for where, example, schema in found:
        errors = list(contract._validator(schema).iter_errors(example))
        assert not errors, f"{where}: {errors[0].message}"
    names = {w.split("/")[3] for w, _, _ in found if w.startswith("#/components/schemas/")}
    assert {"FeederCreate", "FeederUpdate", "PricesPut", "ControlRequestCreate", "ControlResponse"} <= names


def test_every_operation_names_its_scope_and_error_causes():
    scheme = contract.document()["components"]["securitySchemes"]["HTTPBearer"]
    assert scheme["scheme"] == "bearer" and "read < write < admin" in scheme["description"]
    for method, path, op in _operations():
        name = f"{method.upper()} {path}"
        assert op["summary"] and op["description"] and op["operationId"], name
        scope = op.get("x-required-scope")
        if path == "/healthz":
            assert scope is None and "security" not in op
            continue
        assert scope in SCOPES, name
        assert op["security"] == [{"HTTPBearer": [scope]}], name
        assert f"**Required scope:** `{scope}`" in op["description"], name
        assert {"401", "403"} <= set(op["responses"]), name
        for code, resp in op["responses"].items():
            if code.startswith("4") or (code == "503" and path.startswith("/v1/")):
                media = resp["content"]["application/problem+json"]
                assert media["schema"] == {"$ref": "#/components/schemas/Problem"}, (name, code)
                assert len(resp["description"]) > 20, (name, code)
        if path.startswith("/v1/"):
            assert "Retry-After" in op["responses"]["503"]["headers"], name
    control = contract.document()["paths"]["/v1/feeders/{feeder_id}/control-requests"]["post"]
    causes = control["responses"]["409"]["description"]
    for cause in ("Idempotency-Key", "already answered", "older than", "concurrent"):
        assert cause in causes
    assert "Idempotent-Replayed" in control["responses"]["200"]["headers"]


def test_the_time_length_and_cross_field_rules_are_in_the_schema():
    schemas = contract.document()["components"]["schemas"]
    req = schemas["ControlRequestCreate"]["properties"]
    rule = {"steps_per_day": 144, "steps_per_hour": 6, "hour_of": "interval_start"}
    pv, draw = schemas["PvForecast"]["properties"]["p_kw"], schemas["DrawForecast"]["properties"]["draw_kwh"]
    for prop in (req["p_load_forecast_kw"], pv, draw):
        assert prop["x-length"] == rule and "144 - 6h" in prop["description"]
    assert "full hour of the feeder's local standard time" in req["interval_start"]["description"]
    assert "every EWH group" in req["ewh_states"]["x-rule"]
    assert "every PV group" in req["pv_forecasts"]["x-rule"]
    assert "PVDR_DEADLINE_MAX_S" in req["deadline_s"]["description"]
    assert "soc_max_kwh" in schemas["EwhState"]["properties"]["soc_kwh"]["x-rule"]
    for cfg in ("FeederCreate", "FeederUpdate", "FeederPublic"):
        assert schemas[cfg]["properties"]["p_min_kw"]["x-rule"] == "p_min_kw < p_max_kw"


@pytest.fixture
def doc(env) -> DocumentClient:
    """A document client over ``env`` with a token of each scope bound to the example feeder."""
    factory = env.app.state.service.factory
    fid = contract.document()["components"]["schemas"]["FeederCreate"]["examples"][0]["feeder_id"]
    tokens = {scope: create_api_key(factory, scope, [fid])[1] for scope in SCOPES}
    return DocumentClient(env.client, contract.document(), tokens)


def _path_params(doc: DocumentClient, operation_id: str) -> dict[str, str]:
    _, _, op = doc.ops[operation_id]
    return {p["name"]: p["schema"]["examples"][0] for p in op.get("parameters", []) if p["in"] == "path"}


def _body(doc: DocumentClient, operation_id: str) -> Any:
    return doc.body_example(operation_id) if "requestBody" in doc.ops[operation_id][2] else None


def test_the_request_examples_are_accepted(doc):
    for operation_id in ("create_feeder", "update_feeder", "put_prices", "create_control_request"):
        r = doc.call(operation_id, _path_params(doc, operation_id), _body(doc, operation_id))
        assert r.status_code == doc.success_status(operation_id), (operation_id, r.text)
    assert doc.call("get_plan", {"feeder_id": "feeder-1"}).json()["n_steps"] == 96


def test_the_documented_scope_is_the_enforced_one(doc):
    doc.call("create_feeder", body=doc.body_example("create_feeder"))
    # a key within the tokens' binding, so that the key routes act on one that exists
    key_id = doc.call("create_api_key", body=doc.body_example("create_api_key")).json()["key_id"]
    for operation_id, (method, path, op) in doc.ops.items():
        scope = op.get("x-required-scope")
        if scope is None:
            continue
        params, body = _path_params(doc, operation_id), _body(doc, operation_id)
        if "key_id" in params:
            params["key_id"] = key_id
        below = SCOPES[: SCOPES.index(scope)]
        for weaker in below:
            r = DocumentClient(doc.http, doc.doc, {scope: doc.tokens[weaker]}).call(
                operation_id, params, body
            )
            assert r.status_code == 403, (method, path, weaker)
        r = doc.call(operation_id, params, body)
        assert r.status_code not in (401, 403), (method, path, scope, r.text)


def test_the_answer_example_is_the_services_answer(doc):
    """The ControlResponse example is what the service (default solver) answers at 23:00 of the example
    day, after the 08:00 example request, up to ids, times and solve times."""
    doc.http.app.dependency_overrides.pop(get_solve_fn)
    for operation_id in ("create_feeder", "put_prices", "create_control_request"):
        doc.call(operation_id, _path_params(doc, operation_id), _body(doc, operation_id))
    example = doc.resolve({"$ref": "#/components/schemas/ControlResponse"})["examples"][0]
    body = doc.body_example("create_control_request")
    body.update(
        interval_start=example["interval_start"],
        p_transformer_measured_kw=14.2,
        ewh_states=[{"group_id": e["group_id"], "soc_kwh": e["soc_kwh"][0]} for e in example["plan"]["ewh"]],
        pv_forecasts=[{"group_id": p["group_id"], "p_kw": [0.0] * 6} for p in example["plan"]["pv"]],
        p_load_forecast_kw=body["p_load_forecast_kw"][-6:],
    )
    got = doc.call("create_control_request", {"feeder_id": "feeder-1"}, body).json()
    assert got["commands"] == example["commands"]
    assert {**got["plan"], "control_request_id": ""} == {**example["plan"], "control_request_id": ""}
    timing = ("solve_time_s", "solver_time_limit_s")
    assert {k: v for k, v in got["diagnostics"].items() if k not in timing} == {
        k: v for k, v in example["diagnostics"].items() if k not in timing
    }


def test_every_link_names_an_operation_and_its_parameters():
    ops = {op["operationId"]: op for _, _, op in _operations()}
    schemas = contract.document()["components"]["schemas"]
    n = 0
    for method, path, op in _operations():
        for code, resp in op["responses"].items():
            for name, target in resp.get("links", {}).items():
                params = {p["name"] for p in ops[target["operationId"]].get("parameters", [])}
                body = schemas[resp["content"]["application/json"]["schema"]["$ref"].rsplit("/", 1)[-1]]
                for param, expression in target["parameters"].items():
                    assert param in params, (method, path, code, name, param)
                    assert expression.removeprefix("$response.body#/") in body["properties"], expression
                n += 1
    assert n >= 6
