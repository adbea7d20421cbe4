"""The contract alone is enough for a client: a client written from api/openapi.json runs a day."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from api.auth import create_api_key
from api.deps import get_solve_fn
from api.main import create_app
from api.schemas import EXAMPLE_FEEDER
from tests.api import doc_client
from tests.api.conftest import make_settings, quick_solve


def test_the_document_client_imports_nothing_of_the_service():
    tree = ast.parse(Path(doc_client.__file__).read_text())
    modules = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    modules |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    stdlib = {"__future__", "collections", "copy", "datetime", "json", "pathlib", "typing"}
    assert {m.split(".")[0] for m in modules} <= stdlib | {"httpx", "jsonschema"}


@pytest.fixture
def service(tmp_path):
    """The service in-process, with a token of each scope bound to the example feeder."""
    app = create_app(make_settings(tmp_path))
    app.dependency_overrides[get_solve_fn] = lambda: quick_solve
    factory = app.state.service.factory
    fid = EXAMPLE_FEEDER["feeder_id"]
    tokens = {scope: create_api_key(factory, scope, [fid])[1] for scope in ("read", "write", "admin")}
    with TestClient(app) as http:
        yield http, tokens


def test_a_client_from_the_document_alone_runs_a_day(service):
    http, tokens = service
    client = doc_client.DocumentClient(http, doc_client.load_document(), tokens)
    day = doc_client.run_day(client)

    assert len(day["answers"]) == 24
    for hour, (body, answer) in enumerate(day["answers"]):
        n = 144 - 6 * hour
        assert len(body["p_load_forecast_kw"]) == n
        assert all(len(fc["p_kw"]) == n for fc in body["pv_forecasts"])
        assert answer["plan"]["start_step"] == 6 * hour and answer["plan"]["n_steps"] == n
        assert all(len(c["on"]) == 6 for c in answer["commands"]["ewh"])
    status, replayed, again = day["replay"]
    assert (status, replayed) == (200, "true") and again == day["answers"][-1][1]
    assert day["conflict"] == 409
    assert day["plan"] == day["answers"][-1][1]["plan"]
