"""A bounded schemathesis run over every operation (in-process ASGI): no 5xx, no off-schema answer."""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from api.auth import create_api_key
from api.deps import get_solve_fn
from api.main import create_app
from tests.api.conftest import make_settings, quick_solve

_TMP = Path(tempfile.mkdtemp(prefix="pvdr-st-"))
atexit.register(shutil.rmtree, _TMP, True)

APP = create_app(make_settings(_TMP, max_body_bytes=64_000))
APP.dependency_overrides[get_solve_fn] = lambda: quick_solve
_, TOKEN = create_api_key(APP.state.service.factory, "admin", ["*"])

schema = schemathesis.openapi.from_asgi("/openapi.json", APP)

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]


@pytest.mark.slow
@schema.parametrize()
@settings(
    max_examples=8,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large],
    derandomize=True,
)
def test_api_keeps_its_contract_under_generated_input(case):
    case.call_and_validate(headers={"Authorization": f"Bearer {TOKEN}"}, checks=CHECKS)
