"""A killed service resumes from its database: `pvdr serve` as a subprocess, SIGKILLed between two hours."""

from __future__ import annotations

import subprocess
from pathlib import Path

import httpx
import pytest

from api.client import ControllerClient
from api.errors import ConflictError
from api.launch import free_port, kill_service, launch_service, wait_healthy
from api.schemas import ControlRequestCreate, FeederCreate
from tests.api.conftest import DAY, PRICES, control_body, feeder_config, needs_pvdr, service_files


def _start(url: str, port: int, log: Path) -> subprocess.Popen[bytes]:
    env = {"PVDR_DATABASE_URL": url, "PVDR_SOLVER_EXECUTOR": "thread", "PVDR_DEADLINE_DEFAULT_S": "5"}
    proc = launch_service(port, log, (), env)
    try:
        wait_healthy(f"http://127.0.0.1:{port}", proc, timeout_s=60.0)
    except RuntimeError as exc:
        kill_service(proc)
        raise AssertionError(f"{exc}: {log.read_text()[-2000:]}") from None
    return proc


@pytest.mark.slow
@needs_pvdr
def test_sigkill_between_two_hours_resumes_from_stored_state(tmp_path):
    url, token, port, log = service_files(tmp_path)
    proc = _start(url, port, log)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0) as http:
            client = ControllerClient(http, token)
            client.register_feeder(FeederCreate.model_validate(feeder_config("f1")))
            client.put_prices("f1", DAY, PRICES)
            first = client.control("f1", ControlRequestCreate.model_validate(control_body(8, soc_kwh=2.0)))
        kill_service(proc)
        port = free_port()
        proc = _start(url, port, log)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0) as http:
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
