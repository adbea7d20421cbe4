"""Two OS processes on loopback: ``pvdr serve`` and the plant, against the same code in-process.

* ``pvdr simulate --controller-url`` against a real ``pvdr serve`` gives the same summary as
  ``pvdr simulate`` in-process on the same seed (every number except timings and ``controller``).
* Kill test: the controller process is SIGKILLed in the middle of a simulated week and restarted on the same
  database and port; the plant's client retries with backoff across the restart and the run ends with the
  results of an uninterrupted run (no missed hour). The week is 2015-01-01..07 (days 0-6): winter days
  solve in about 2 s each, so both runs fit in about a minute on a 2-core machine; summer weeks take
  several times longer.

Only 127.0.0.1 is used; every process started here is killed in a ``finally``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import pytest

from api.client import ControllerClient
from api.inprocess import in_process_client
from api.launch import free_port, kill_service, launch_service, wait_healthy
from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.inputs.reference_data import load_reference_year
from plant_sim.loop.closed_loop import ClosedLoop, LoopResult, Scenario
from plant_sim.loop.summary import summarise

PVDR = str(Path(sys.executable).with_name("pvdr"))
P_MIN_KW = -155.0
#: The in-process app's default deadline (api.inprocess); the service gets the same, so no solve is cut.
DEADLINE_S = 30.0
NOT_COMPARED = ("solve_seconds", "http_seconds", "powerflow_seconds", "wall_seconds", "controller")

pytestmark = pytest.mark.slow


@dataclass
class Service:
    """A ``pvdr serve`` process on 127.0.0.1 with its SQLite file; restartable on the same port."""

    db_url: str
    port: int
    token: str
    log: Path
    proc: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def env(self) -> dict[str, str]:
        return {
            **os.environ,
            "PVDR_DATABASE_URL": self.db_url,
            "PVDR_LOG_LEVEL": "WARNING",
            "PVDR_DEADLINE_DEFAULT_S": str(DEADLINE_S),
        }

    def start(self, timeout_s: float = 60.0) -> float:
        """Start the process and wait for ``/healthz``; return the start-up time [s]."""
        args = ["--solver-executor", "thread", "--solver-workers", "1"]
        self.proc = launch_service(self.port, self.log, args, self.env())
        try:
            return wait_healthy(self.url, self.proc, timeout_s, poll_s=0.05)
        except RuntimeError as exc:
            raise RuntimeError(f"{exc}: {self.log.read_text()}") from None

    def kill(self) -> None:
        """SIGKILL the process (and its process group) and wait for it."""
        if self.proc is not None:
            kill_service(self.proc)


@pytest.fixture
def service(tmp_path: Path) -> Iterator[Service]:
    db_url = f"sqlite:///{tmp_path / 'controller.sqlite'}"
    created = subprocess.run(
        [PVDR, "api-key", "create", "--admin", "--database-url", db_url],
        check=True,
        capture_output=True,
        text=True,
        timeout=120,
    )
    svc = Service(db_url=db_url, port=free_port(), token=created.stdout.strip(), log=tmp_path / "serve.log")
    try:
        svc.start()
        yield svc
    finally:
        svc.kill()


def _simulate(*extra: str, env: dict[str, str] | None = None) -> dict[str, object]:
    cmd = [PVDR, "simulate", "--mode", "mpc", "--penetration", "0.7", "--start", "2015-06-20", "--days", "1"]
    cmd += ["--p-min-kw", str(P_MIN_KW), "--seed", "3", "--json", *extra]
    done = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300, env=env)
    return json.loads(done.stdout)


def test_http_and_in_process_give_identical_results(service: Service):
    over_http = _simulate("--controller-url", service.url, "--token", service.token)
    in_process = _simulate()
    assert over_http["controller"] == service.url and in_process["controller"] == "in-process"
    assert over_http["control_hours"] == 24 and over_http["missed_control_hours"] == 0
    a = {k: v for k, v in over_http.items() if k not in NOT_COMPARED}
    b = {k: v for k, v in in_process.items() if k not in NOT_COMPARED}
    assert a == b


def test_token_from_the_environment(service: Service):
    """``PVDR_TOKEN`` (the compose file's way) replaces ``--token``."""
    summary = _simulate("--controller-url", service.url, env={**os.environ, "PVDR_TOKEN": service.token})
    assert summary["missed_control_hours"] == 0


# ---------------------------------------------------------------------------------------------- kill test
WEEK = {"start_day": 0, "n_days": 7}
KILL_AFTER_HOURS = 84  # the middle of the week (day 4, 12:00)


def _week(feeder_id: str) -> Scenario:
    return Scenario(mode="mpc", penetration=0.7, p_min_kw=P_MIN_KW, seed=0, feeder_id=feeder_id, **WEEK)


def test_kill_and_restart_the_controller_mid_week(service: Service):
    year, feeder = load_reference_year(seed=0), load_reference_feeder()
    reached = threading.Event()
    outcome: dict[str, object] = {}

    def progress(done_h: int, total_h: int) -> None:
        if done_h == KILL_AFTER_HOURS:
            reached.set()
            time.sleep(0.2)  # the next hour's request is on its way when the kill lands

    def plant() -> None:
        try:
            with httpx.Client(base_url=service.url, timeout=120.0) as http:
                client = ControllerClient(http, service.token, retries=8, backoff_s=0.5)
                outcome["result"] = ClosedLoop(year, feeder, _week("kill-test"), client).run(progress)
        except BaseException as exc:  # noqa: BLE001 - handed to the test thread and re-raised there
            outcome["error"] = exc

    worker = threading.Thread(target=plant, daemon=True)
    worker.start()
    try:
        assert reached.wait(300.0), "the plant did not reach the middle of the week"
        old_pid = service.proc.pid  # type: ignore[union-attr]
        service.kill()
        time.sleep(1.0)  # the plant is now retrying against a dead port
        restart_s = service.start()
        assert service.proc.pid != old_pid  # type: ignore[union-attr]
        worker.join(600.0)
        assert not worker.is_alive(), "the plant did not finish after the restart"
    finally:
        if worker.is_alive():
            service.kill()
            worker.join(30.0)
    if "error" in outcome:
        raise outcome["error"]  # type: ignore[misc]
    killed: LoopResult = outcome["result"]  # type: ignore[assignment]
    assert restart_s < 30.0

    with in_process_client() as client:
        clean = ClosedLoop(year, feeder, _week("uninterrupted"), client).run()
    assert killed.missed_hours == 0 and killed.control_hours == 7 * 24
    a = {k: v for k, v in summarise(killed, feeder.has_ewh).items() if k not in NOT_COMPARED}
    b = {k: v for k, v in summarise(clean, feeder.has_ewh).items() if k not in NOT_COMPARED}
    assert a == b
    np.testing.assert_array_equal(killed.ewh_cmd, clean.ewh_cmd)
    for name in ("ewh_p_kw", "pv_kw", "shed_planned_kw", "p_transformer_kw", "soc_kwh"):
        np.testing.assert_array_equal(getattr(killed.plant, name), getattr(clean.plant, name), err_msg=name)
