"""A client of the controller service written from ``api/openapi.json`` alone: it imports nothing of ``api``.

Operations are found by ``operationId``; paths, methods, required fields, scopes, success statuses, header
names, examples and the series lengths (``x-length``) come from the document, and every request and answer
is validated against it (jsonschema 2020-12). :func:`run_day` drives one feeder through a day.
"""

from __future__ import annotations

import copy
import datetime as dt
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import httpx
import jsonschema

DOCUMENT_PATH = Path(__file__).resolve().parents[2] / "api" / "openapi.json"


class DocumentClient:
    """Calls the operations of ``document`` over ``http`` with the token of each operation's scope.

    Parameters
    ----------
    tokens : bearer token per scope name (``read``, ``write``, ``admin``).
    """

    def __init__(self, http: httpx.Client, document: dict[str, Any], tokens: Mapping[str, str]):
        self.http = http
        self.doc = document
        self.tokens = dict(tokens)
        self.ops = {
            op["operationId"]: (method.upper(), path, op)
            for path, item in document["paths"].items()
            for method, op in item.items()
        }

    def resolve(self, schema: dict[str, Any]) -> dict[str, Any]:
        """``schema`` with its top-level ``$ref`` followed and a nullable ``anyOf`` reduced to the
        non-null part."""
        while True:
            if "$ref" in schema:
                name = schema["$ref"].rsplit("/", 1)[-1]
                schema = self.doc["components"]["schemas"][name]
            elif "anyOf" in schema:
                schema = next(s for s in schema["anyOf"] if s.get("type") != "null")
            else:
                return schema

    def validate(self, instance: Any, schema: dict[str, Any]) -> None:
        root = {**schema, "components": self.doc["components"]}
        jsonschema.Draft202012Validator(root, format_checker=jsonschema.FormatChecker()).validate(instance)

    def body_schema(self, operation_id: str) -> dict[str, Any]:
        return self.ops[operation_id][2]["requestBody"]["content"]["application/json"]["schema"]

    def body_example(self, operation_id: str) -> Any:
        """The first example of the operation's request body schema (a copy)."""
        return copy.deepcopy(self.resolve(self.body_schema(operation_id))["examples"][0])

    def parameter_example(self, operation_id: str, name: str) -> Any:
        param = next(p for p in self.ops[operation_id][2]["parameters"] if p["name"] == name)
        return param["schema"]["examples"][0]

    def success_status(self, operation_id: str) -> int:
        """The operation's first documented 2xx status (the one of a new resource when there are two)."""
        codes = sorted(int(c) for c in self.ops[operation_id][2]["responses"] if c.startswith("2"))
        return codes[-1] if 201 in codes else codes[0]

    def link(self, operation_id: str, response: httpx.Response, name: str) -> tuple[str, dict[str, str]]:
        """The target operation of the answer's link ``name`` and its parameters taken from the answer."""
        target = self.ops[operation_id][2]["responses"][str(response.status_code)]["links"][name]
        params = {}
        for param, expression in target["parameters"].items():
            value = response.json()
            for part in expression.removeprefix("$response.body#/").split("/"):
                value = value[part]
            params[param] = value
        return target["operationId"], params

    def call(
        self,
        operation_id: str,
        path_params: Mapping[str, str] | None = None,
        body: Any = None,
        headers: Mapping[str, str] | None = None,
    ) -> httpx.Response:
        """Send the operation; the body and the answer are checked against the document."""
        method, template, op = self.ops[operation_id]
        params = dict(path_params or {})
        for p in op.get("parameters", []):
            if p["in"] == "path":
                assert p["name"] in params, f"{operation_id}: path parameter {p['name']} is required"
                template = template.replace("{" + p["name"] + "}", params[p["name"]])
        send = dict(headers or {})
        for requirement in op.get("security", []):
            for scheme_name, scopes in requirement.items():
                scheme = self.doc["components"]["securitySchemes"][scheme_name]
                assert scheme["type"] == "http" and scheme["scheme"] == "bearer"
                assert scopes == [op["x-required-scope"]]
                send["Authorization"] = f"Bearer {self.tokens[scopes[0]]}"
        if body is not None:
            schema = self.body_schema(operation_id)
            missing = set(self.resolve(schema).get("required", [])) - set(body)
            assert not missing, f"{operation_id}: required fields {sorted(missing)} missing"
            self.validate(body, schema)
        r = self.http.request(method, template, json=body, headers=send)
        documented = op["responses"].get(str(r.status_code))
        assert documented is not None, f"{operation_id}: status {r.status_code} is not documented"
        media = r.headers.get("content-type", "").split(";")[0]
        if media.endswith("json"):
            self.validate(r.json(), documented["content"][media]["schema"])
        return r


def series_fields(client: DocumentClient, schema: dict[str, Any]) -> dict[str, Any]:
    """``{field: x-length rule | nested fields}`` of the series in a request schema (arrays of objects
    are followed into their items)."""
    out: dict[str, Any] = {}
    for name, sub in client.resolve(schema).get("properties", {}).items():
        sub = client.resolve(sub)
        if "x-length" in sub:
            out[name] = sub["x-length"]
        elif sub.get("type") == "array" and "$ref" in sub.get("items", {}):
            nested = series_fields(client, sub["items"])
            if nested:
                out[name] = nested
    return out


def fit(body: dict[str, Any], fields: dict[str, Any], n: int) -> None:
    """Give every series of ``body`` ``n`` values: the last ``n`` of the example's values to midnight,
    padded in front with its first value."""
    for name, rule in fields.items():
        if name not in body or body[name] is None:
            continue
        if "steps_per_day" in rule:
            values = body[name]
            body[name] = ([values[0]] * max(0, n - len(values)) + values)[-n:]
        else:
            for item in body[name]:
                fit(item, rule, n)


def run_day(client: DocumentClient) -> dict[str, Any]:
    """Register the example feeder, store the example day's prices, request every hour 0..23, replay
    the last hour, provoke a 409 and read the plan; what happened, for the caller to check."""
    feeder = client.body_example("create_feeder")
    fid = feeder["feeder_id"]
    created = client.call("create_feeder", body=feeder)
    assert created.status_code == client.success_status("create_feeder"), created.text
    day = client.parameter_example("put_prices", "date")
    op, params = client.link("create_feeder", created, "PutPrices")
    r = client.call(op, {**params, "date": day}, client.body_example(op))
    assert r.status_code == client.success_status(op), r.text
    op, control_params = client.link("create_feeder", created, "CreateControlRequest")

    example = client.body_example("create_control_request")
    fields = series_fields(client, client.body_schema("create_control_request"))
    offset = dt.datetime.fromisoformat(example["interval_start"]).utcoffset()
    zone = dt.timezone(offset or dt.timedelta(0))
    by_id = {fc["group_id"]: fc for fc in example["pv_forecasts"]}
    answers = []
    for hour in range(24):
        start = dt.datetime.fromisoformat(f"{day}T{hour:02d}:00:00").replace(tzinfo=zone)
        body = copy.deepcopy(example)
        body["interval_start"] = start.isoformat()
        body["ewh_states"] = [
            {"group_id": g["group_id"], "soc_kwh": 0.5 * g["soc_max_kwh"]} for g in feeder["ewh_groups"]
        ]
        body["pv_forecasts"] = [copy.deepcopy(by_id[g["group_id"]]) for g in feeder["pv_groups"]]
        rule = fields["p_load_forecast_kw"]
        fit(body, fields, rule["steps_per_day"] - rule["steps_per_hour"] * hour)
        key = {"Idempotency-Key": f"{fid}@{body['interval_start']}"}
        r = client.call(op, control_params, body, key)
        assert r.status_code == client.success_status(op), r.text
        answers.append((body, r.json()))

    last_body = answers[-1][0]
    replay = client.call(op, control_params, last_body, key)
    header = next(iter(client.ops["create_control_request"][2]["responses"]["200"]["headers"]))
    changed = {**last_body, "p_transformer_measured_kw": last_body["p_transformer_measured_kw"] + 1.0}
    conflict = client.call(op, control_params, changed, key)
    plan = client.call(*client.link(op, r, "GetPlan"))
    return {
        "answers": answers,
        "replay": (replay.status_code, replay.headers.get(header), replay.json()),
        "conflict": conflict.status_code,
        "plan": plan.json(),
    }


def load_document() -> dict[str, Any]:
    return json.loads(DOCUMENT_PATH.read_text())
