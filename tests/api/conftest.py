"""Fixtures of the service tests: an app on a temporary database, tokens, a feeder and request builders.

The database is a temporary SQLite file unless a test is parametrised with :data:`BOTH_BACKENDS`, which
runs it once more on a fresh database of a throwaway PostgreSQL cluster (:mod:`tests.api.pg`, started once
per session). Without PostgreSQL those runs are left out with one line in the summary, except in CI (``CI``
set), where they fail.
"""

from __future__ import annotations

import datetime as dt
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from api.auth import create_api_key, provision_key
from api.deps import get_solve_fn
from api.launch import free_port, kill_service, launch_service, wait_healthy
from api.main import create_app
from api.settings import Settings
from controller.fallback import safe_rule, schedule_costs
from controller.problem import ControlProblem, SolverOptions
from controller.result import SolveResult, SolveStatus
from tests.api import pg

TZ = dt.timezone(dt.timedelta(hours=1))  # Europe/Zurich standard time
DAY = dt.date(2026, 6, 1)


def at_hour(hour: int, day: dt.date = DAY) -> dt.datetime:
    return dt.datetime(day.year, day.month, day.day, hour, tzinfo=TZ)


def feeder_config(feeder_id: str = "f1") -> dict:
    profile = [0.05] * 144
    for k in range(36, 54):  # morning peak
        profile[k] = 0.4
    for k in range(108, 126):  # evening peak
        profile[k] = 0.3
    return {
        "feeder_id": feeder_id,
        "name": "test feeder",
        "timezone": "Europe/Zurich",
        "p_min_kw": -60.0,
        "p_max_kw": 220.0,
        "c_shed_eur_per_kwh": 0.342,
        "c_sw_eur": 0.01,
        "ewh_groups": [
            {
                "group_id": "ewh-a",
                "members": [1, 3, 5],
                "p_rated_kw": 13.5,
                "soc_max_kwh": 30.0,
                "draw_profile_kwh": profile,
            },
            {
                "group_id": "ewh-b",
                "members": [2, 4, 6],
                "p_rated_kw": 13.5,
                "soc_max_kwh": 30.0,
                "draw_profile_kwh": profile,
            },
        ],
        "pv_groups": [
            {"group_id": "pv-r", "members": [1, 2, 3], "p_rated_kw": 60.0, "control": "ramp"},
            {"group_id": "pv-g", "members": [4, 5, 6], "p_rated_kw": 60.0, "control": "on_off"},
        ],
    }


def pv_curve(start_step: int, peak_kw: float) -> list[float]:
    k = np.arange(start_step, 144)
    x = np.clip(np.sin(math.pi * (k - 36) / 84.0), 0.0, None) * peak_kw  # 06:00..20:00
    x[(k < 36) | (k > 120)] = 0.0
    return [round(float(v), 3) for v in x]


def control_body(hour: int, soc_kwh: float = 12.0, day: dt.date = DAY, pv_peak_kw: float = 55.0) -> dict:
    start = 6 * hour
    n = 144 - start
    return {
        "interval_start": at_hour(hour, day).isoformat(),
        "resolution": "PT10M",
        "p_transformer_measured_kw": 20.0,
        "ewh_states": [{"group_id": "ewh-a", "soc_kwh": soc_kwh}, {"group_id": "ewh-b", "soc_kwh": soc_kwh}],
        "pv_forecasts": [
            {"group_id": "pv-r", "p_kw": pv_curve(start, pv_peak_kw)},
            {"group_id": "pv-g", "p_kw": pv_curve(start, pv_peak_kw)},
        ],
        "p_load_forecast_kw": [15.0] * n,
    }


PRICES = [40.0 + 20.0 * math.sin(2 * math.pi * (h - 4) / 24) for h in range(24)]


def quick_solve(problem: ControlProblem, options: SolverOptions) -> SolveResult:
    """A fast, deterministic stand-in for the MILP (the safe rule reported as optimal)."""
    sch = safe_rule(problem)
    c = schedule_costs(problem, sch)
    return SolveResult(
        status=SolveStatus.OPTIMAL,
        termination="stub",
        objective_eur=c["objective_eur"],
        spot_cost_eur=c["spot_cost_eur"],
        shed_cost_eur=c["shed_cost_eur"],
        switching_cost_eur=c["switching_cost_eur"],
        slack_penalty_eur=0.0,
        mip_gap=0.0,
        solve_seconds=0.001,
        route="stub",
        schedule=sch,
    )


@dataclass
class Env:
    app: object
    client: TestClient
    admin: str
    tokens: dict[str, str]

    def h(self, token: str | None = None) -> dict[str, str]:
        return {"Authorization": f"Bearer {token or self.admin}"}


def make_settings(tmp_path, **kw) -> Settings:
    base = {
        "database_url": f"sqlite:///{tmp_path / 'svc.sqlite'}",
        "solver_executor": "thread",
        "solver_workers": 2,
        "deadline_default_s": 5.0,
        "log_level": "WARNING",
    }
    base.update(kw)
    return Settings(**base)


#: Parametrise a test (or a module's ``pytestmark``) over the storage backends.
BOTH_BACKENDS = pytest.mark.parametrize("backend", ["sqlite", "postgresql"], indirect=True)


@pytest.fixture(scope="session")
def pg_cluster() -> Iterator[pg.Cluster]:
    """The session's PostgreSQL cluster (a failure in CI where none can be started)."""
    why = pg.missing()
    if why is not None:
        pytest.fail(f"CI needs PostgreSQL: {why}" if os.environ.get("CI") else why)
    bindir = pg.find_bindir()
    assert bindir is not None
    cluster = pg.Cluster.start(bindir)
    yield cluster
    cluster.stop()


_PG_SKIPPED = pytest.StashKey[tuple[int, str]]()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Outside CI and without PostgreSQL, leave its tests out (one line in the summary says so)."""
    why = pg.missing()
    if why is None or os.environ.get("CI"):
        return
    on_pg = [
        i for i in items if getattr(i, "callspec", None) and i.callspec.params.get("backend") == "postgresql"
    ]
    if on_pg:
        items[:] = [i for i in items if i not in on_pg]
        config.hook.pytest_deselected(items=on_pg)
        config.stash[_PG_SKIPPED] = (len(on_pg), why)


def pytest_terminal_summary(terminalreporter, config: pytest.Config) -> None:  # type: ignore[no-untyped-def]
    if _PG_SKIPPED in config.stash:
        n, why = config.stash[_PG_SKIPPED]
        terminalreporter.write_line(f"PostgreSQL tests skipped ({n}): {why}", yellow=True)


@pytest.fixture
def backend(request) -> str:
    """``"sqlite"`` unless parametrised (:data:`BOTH_BACKENDS`)."""
    return getattr(request, "param", "sqlite")


@pytest.fixture
def database_url(backend, tmp_path, request) -> str:
    """A fresh, empty database of ``backend``: an SQLite file in ``tmp_path`` or a PostgreSQL database."""
    if backend == "postgresql":
        return request.getfixturevalue("pg_cluster").create_database()
    return f"sqlite:///{tmp_path / 'svc.sqlite'}"


@pytest.fixture
def env(tmp_path, database_url) -> Iterator[Env]:
    app = create_app(make_settings(tmp_path, database_url=database_url))
    app.dependency_overrides[get_solve_fn] = lambda: quick_solve
    factory = app.state.service.factory
    _, admin = create_api_key(factory, "admin", ["*"], "admin")
    tokens = {
        "f1_write": create_api_key(factory, "write", ["f1"])[1],
        "f1_read": create_api_key(factory, "read", ["f1"])[1],
        "f2_write": create_api_key(factory, "write", ["f2"])[1],
    }
    with TestClient(app) as client:
        yield Env(app, client, admin, tokens)


def register_feeders(env: Env, feeder_ids: tuple[str, ...] = ("f1", "f2")) -> Env:
    """Register the feeders ``feeder_ids`` and store the day's prices for each; ``env`` back."""
    for fid in feeder_ids:
        r = env.client.post("/v1/feeders", json=feeder_config(fid), headers=env.h())
        assert r.status_code == 201, r.text
        r = env.client.put(
            f"/v1/feeders/{fid}/prices/{DAY.isoformat()}", json={"price_eur_per_mwh": PRICES}, headers=env.h()
        )
        assert r.status_code == 200, r.text
    return env


@pytest.fixture
def feeder(env: Env) -> Env:
    """``env`` with feeders f1 and f2 registered and the day's prices stored for both."""
    return register_feeders(env)


#: The ``pvdr`` entry point next to this interpreter; tests that start ``pvdr serve`` need it.
PVDR = Path(sys.executable).with_name("pvdr")
needs_pvdr = pytest.mark.skipif(
    not PVDR.exists(), reason="pvdr entry point not installed in this environment"
)


def service_files(tmp_path: Path) -> tuple[str, str, int, Path]:
    """What a ``pvdr serve`` subprocess needs: ``(database URL, admin token in it, free port, log file)``."""
    url = f"sqlite:///{tmp_path / 'svc.sqlite'}"
    _, token = provision_key(url, "admin", ["*"])
    return url, token, free_port(), tmp_path / "server.log"


def start_service(url: str, log: Path, **env: str) -> tuple[subprocess.Popen[bytes], str]:
    """``pvdr serve`` on database ``url`` (thread solver, 5 s deadline) on a free port, once healthy.

    ``env`` holds further ``PVDR_*`` variables, over those defaults. Returns ``(process, base URL)``; the
    service's output is appended to ``log``.
    """
    port = free_port()
    env = {"PVDR_DATABASE_URL": url, "PVDR_SOLVER_EXECUTOR": "thread", "PVDR_DEADLINE_DEFAULT_S": "5", **env}
    proc = launch_service(port, log, (), env)
    try:
        wait_healthy(f"http://127.0.0.1:{port}", proc, timeout_s=60.0)
    except RuntimeError as exc:
        kill_service(proc)
        raise AssertionError(f"{exc}: {log.read_text()[-2000:]}") from None
    return proc, f"http://127.0.0.1:{port}"


def die(problem: ControlProblem, options: SolverOptions) -> SolveResult:
    """A solver whose worker process dies on the spot."""
    import os

    os._exit(3)


def report_pid_then_stall(pid_path: str, problem: ControlProblem, options: SolverOptions) -> SolveResult:
    """A solver that writes its process id to ``pid_path`` and then hangs for two minutes (bind the path
    with :func:`functools.partial`; the result is picklable, so it runs in a process pool)."""
    import os
    import time
    from pathlib import Path

    Path(pid_path).write_text(str(os.getpid()))
    time.sleep(120.0)
    return quick_solve(problem, options)
