"""A killed service resumes from its database: `pvdr serve` as a subprocess, SIGKILLed between two hours."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from api.auth import provision_key
from api.client import ControllerClient
from api.errors import ConflictError
from api.schemas import ControlRequestCreate, FeederCreate
from tests.api.conftest import DAY, PRICES, control_body, feeder_config

PVDR = Path(sys.executable).with_name("pvdr")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(url: str, port: int, log: Path) -> subprocess.Popen:
    env = {
        **os.environ,
        "PVDR_DATABASE_URL": url,
        "PVDR_SOLVER_EXECUTOR": "thread",
        "PVDR_DEADLINE_DEFAULT_S": "5",
    }
    with log.open("ab") as fh:
        proc = subprocess.Popen(
            [str(PVDR), "serve", "--host", "127.0.0.1", "--port", str(port)],
            env=env,
            stdout=fh,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"server exited: {log.read_text()[-2000:]}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1.0).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise AssertionError("server did not come up")


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10.0)


@pytest.mark.slow
@pytest.mark.skipif(not PVDR.exists(), reason="pvdr entry point not installed in this environment")
def test_sigkill_between_two_hours_resumes_from_stored_state(tmp_path):
    url = f"sqlite:///{tmp_path / 'svc.sqlite'}"
    _, token = provision_key(url, "admin", ["*"])
    port = _free_port()
    log = tmp_path / "server.log"
    proc = _start(url, port, log)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0) as http:
            client = ControllerClient(http, token)
            client.register_feeder(FeederCreate.model_validate(feeder_config("f1")))
            client.put_prices("f1", DAY, PRICES)
            first = client.control("f1", ControlRequestCreate.model_validate(control_body(8, soc_kwh=2.0)))
        _kill(proc)
        port = _free_port()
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
        _kill(proc)
    assert "Authorization" not in log.read_text() and token not in log.read_text()
