"""The controller installs and runs without the simulator: no plant_sim, none of the [sim] extra's packages.

Each check runs in a fresh interpreter in which importing the simulator or any of its dependencies fails
as it does in the controller image (``ModuleNotFoundError``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from tests.api.conftest import DAY, PRICES, control_body, feeder_config

# plant_sim itself and every distribution of the sim / reproduce / dev extras that the controller lacks
ABSENT = (
    "plant_sim",
    "pandas",
    "pyarrow",
    "power_grid_model",
    "matplotlib",
    "tqdm",
    "pvlib",
    "dask",
    "distributed",
    "pandapower",
)

PVDR = "import sys; from pvdr.cli import app; sys.argv = ['pvdr', *sys.argv[1:]]; app()"

_BLOCKER = textwrap.dedent(
    f"""
    import importlib.abc, sys
    ABSENT = {ABSENT!r}
    class _Absent(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ABSENT:
                raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
            return None
    sys.meta_path.insert(0, _Absent())
    """
)


def _run(code: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", _BLOCKER + textwrap.dedent(code), *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_blocker_blocks():
    done = _run("import pandas")
    assert done.returncode != 0 and "No module named 'pandas'" in done.stderr


@pytest.mark.parametrize(
    "command", [["serve", "--help"], ["api-key", "create", "--help"], ["openapi", "--help"]]
)
def test_service_commands_run(command):
    done = _run(PVDR, *command)
    assert done.returncode == 0, done.stderr
    assert "Usage" in done.stdout


@pytest.mark.slow
def test_the_service_solves_a_control_request(tmp_path):
    """Start-up, auth, a feeder, the day's prices and one hourly control request answered by the MILP."""
    bodies = {
        "feeder": feeder_config("f1"),
        "prices": {"price_eur_per_mwh": PRICES},
        "control": control_body(8),
        "day": DAY.isoformat(),
        "url": f"sqlite:///{tmp_path / 'pvdr.sqlite'}",
    }
    done = _run(
        """
        import json, sys
        from fastapi.testclient import TestClient
        from api.auth import provision_key
        from api.main import create_app
        from api.settings import Settings
        b = json.loads(sys.argv[1])
        app = create_app(Settings(database_url=b["url"], solver_executor="thread"))
        _, token = provision_key(b["url"], "admin", ["*"], "admin")
        h = {"Authorization": f"Bearer {token}"}
        with TestClient(app) as client:
            assert client.get("/healthz").status_code == 200
            assert client.get("/readyz", headers=h).status_code == 200
            assert client.post("/v1/feeders", json=b["feeder"], headers=h).status_code == 201
            r = client.put(f"/v1/feeders/f1/prices/{b['day']}", json=b["prices"], headers=h)
            assert r.status_code == 200, r.text
            r = client.post("/v1/feeders/f1/control-requests", json=b["control"], headers=h)
            assert r.status_code in (200, 201), r.text
            print(r.json()["diagnostics"]["decision_source"])
        """,
        json.dumps(bodies),
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "optimal"


@pytest.mark.parametrize("command", ["simulate", "reproduce", "feeder-report", "demo"])
def test_simulator_commands_say_what_to_install(command):
    done = _run(
        "import sys; from pvdr.cli import app; sys.argv = ['pvdr', *sys.argv[1:]]; app()", command, "--x"
    )
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert "pvdr[sim]" in done.stderr
    assert "Traceback" not in done.stderr
