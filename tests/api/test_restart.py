"""A killed service resumes from its database: `pvdr serve` as a subprocess, SIGKILLed between two hours."""

from __future__ import annotations

import httpx
import pytest

from api.auth import provision_key
from api.client import ControllerClient
from api.errors import ConflictError
from api.launch import kill_service
from api.schemas import ControlRequestCreate, FeederCreate
from tests.api.conftest import (
    BOTH_BACKENDS,
    DAY,
    PRICES,
    control_body,
    feeder_config,
    needs_pvdr,
    start_service,
)


@pytest.mark.slow
@needs_pvdr
@BOTH_BACKENDS
def test_sigkill_between_two_hours_resumes_from_stored_state(tmp_path, database_url):
    url = database_url
    _, token = provision_key(url, "admin", ["*"])
    log = tmp_path / "server.log"
    proc, base_url = start_service(url, log)
    try:
        with httpx.Client(base_url=base_url, timeout=30.0) as http:
            client = ControllerClient(http, token)
            client.register_feeder(FeederCreate.model_validate(feeder_config("f1")))
            client.put_prices("f1", DAY, PRICES)
            first = client.control("f1", ControlRequestCreate.model_validate(control_body(8, soc_kwh=2.0)))
        kill_service(proc)
        proc, base_url = start_service(url, log)
        with httpx.Client(base_url=base_url, timeout=30.0) as http:
            client = ControllerClient(http, token)
            assert client.get_plan("f1") == first.plan
            again = client.control("f1", ControlRequestCreate.model_validate(control_body(8, soc_kwh=2.0)))
            assert client.last_replayed and again == first
            second = client.control("f1", ControlRequestCreate.model_validate(control_body(9, soc_kwh=4.0)))
            assert [e.on_before for e in second.plan.ewh] == [c.on[-1] for c in first.commands.ewh]
            with pytest.raises(ConflictError):
                client.control("f1", ControlRequestCreate.model_validate(control_body(7)))
            assert client.list_commands("f1", limit=1).total == 2 * 6 * 4
    finally:
        kill_service(proc)
    assert "Authorization" not in log.read_text() and token not in log.read_text()
