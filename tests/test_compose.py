"""docker-compose.yml and the Dockerfile match the ``pvdr`` command line (docker itself is not run here).

Every ``pvdr ...`` command of the compose file (services and the usage comments) is parsed by the Typer app's
own click command, so a renamed or removed option, a wrong subcommand or a value of the wrong type fails here.
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path
from urllib.parse import urlparse

import pytest
import typer.main
import yaml

from api.settings import Settings
from pvdr.cli import app

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "docker-compose.yml"
DOCKERFILE = ROOT / "Dockerfile"


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


@pytest.fixture(scope="module")
def cli():  # -> the root click group (typer may vendor its own click, so no click types here)
    group = typer.main.get_command(app)
    assert hasattr(group, "commands")
    return group


def _resolve(cli, argv: list[str]):  # -> (click command, its arguments, its name)
    """The click command of ``pvdr <argv>`` and its remaining arguments."""
    assert argv[0] == "pvdr", argv
    cmd = cli
    rest = list(argv[1:])
    path = ["pvdr"]
    while hasattr(cmd, "commands"):
        assert rest and rest[0] in cmd.commands, f"{' '.join(path)}: no subcommand {rest[:1]}"
        path.append(rest[0])
        cmd = cmd.commands[rest.pop(0)]
    return cmd, rest, " ".join(path)


def _check_command(cli, argv: list[str]):  # -> click context
    """Every option exists and every value parses (the command's callback is not run)."""
    cmd, rest, name = _resolve(cli, argv)
    known = {opt for p in cmd.params for opt in (*p.opts, *getattr(p, "secondary_opts", []))}
    for token in rest:
        if token.startswith("--"):
            assert token.split("=", 1)[0] in known, f"{name}: no option {token}"
    return cmd.make_context(name, rest)


def _commands(compose: dict) -> dict[str, list[str]]:
    out = {}
    for name, svc in compose["services"].items():
        cmd = svc.get("command")
        if cmd is not None:
            out[name] = shlex.split(cmd) if isinstance(cmd, str) else [str(x) for x in cmd]
    return out


def _option(argv: list[str], opt: str) -> str:
    return argv[argv.index(opt) + 1]


def _profile(compose: dict, name: str | None) -> set[str]:
    """Services of profile ``name`` (``None``: those that start without any profile)."""
    profiles = {s: set(svc.get("profiles", ())) for s, svc in compose["services"].items()}
    return {s for s, p in profiles.items() if (name in p if name is not None else not p)}


def test_services(compose):
    assert _profile(compose, None) == {"controller", "simulator"}
    assert _profile(compose, "postgres") == {"postgres", "migrate", "controller-pg"}
    cmds = _commands(compose)
    assert cmds["controller"][:2] == ["pvdr", "serve"]
    assert cmds["simulator"][:2] == ["pvdr", "simulate"]
    assert _option(cmds["controller"], "--host") == "0.0.0.0"


def test_every_pvdr_command_exists_in_the_cli(compose, cli):
    for name, argv in _commands(compose).items():
        ctx = _check_command(cli, argv)
        assert ctx.params, name
    # the usage comments at the top of the file are commands too
    usage = [line for line in COMPOSE.read_text().splitlines() if line.startswith("#") and " pvdr " in line]
    assert usage, "the compose file documents how to create the admin key"
    for line in usage:
        argv = shlex.split(line.split(" pvdr ", 1)[1].split("#", 1)[0])
        _check_command(cli, ["pvdr", *argv])


def test_simulator_reaches_the_controller(compose, cli):
    cmds = _commands(compose)
    url = urlparse(_option(cmds["simulator"], "--controller-url"))
    assert url.hostname == "controller"  # the service name is its host name on the compose network
    assert url.port == int(_option(cmds["controller"], "--port"))
    assert compose["services"]["simulator"]["depends_on"]["controller"]["condition"] == "service_healthy"
    # the token comes from PVDR_TOKEN, the environment variable of --token
    token = next(p for p in cli.commands["simulate"].params if p.name == "token")
    assert token.envvar == "PVDR_TOKEN"
    assert "PVDR_TOKEN" in compose["services"]["simulator"]["environment"]
    assert "--token" not in cmds["simulator"]  # never a secret on a command line


def test_controller_settings_and_volume(compose):
    svc = compose["services"]["controller"]
    env = svc["environment"]
    fields = {f"PVDR_{k.upper()}": k for k in Settings.model_fields}
    assert set(env) <= set(fields), set(env) - set(fields)
    settings = Settings(**{fields[k]: v for k, v in env.items()})  # validated as at start-up
    db_path = settings.database_url.removeprefix("sqlite:///")
    mounts = dict(v.split(":", 1)[::-1] for v in svc["volumes"])  # container path -> source
    mount = next(m for m in mounts if db_path.startswith(m.rstrip("/") + "/"))
    assert mounts[mount] in compose["volumes"], "the database is on a named volume"


def _interpolated(value: str) -> str:
    """``value`` with compose's ``${VAR:-default}`` replaced by the default."""
    return re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", value)


def test_postgres_profile(compose):
    """The profile's replicas reach the postgres service, wait for the one-off migration, skip their own."""
    from sqlalchemy.engine import make_url

    services = compose["services"]
    pg = services["postgres"]
    assert pg["image"].startswith("postgres:15")
    assert pg["healthcheck"]["test"][:2] == ["CMD", "pg_isready"]
    assert any(
        v.endswith(":/var/lib/postgresql/data") and v.split(":")[0] in compose["volumes"]
        for v in pg["volumes"]
    )
    replica, migrate = services["controller-pg"], services["migrate"]
    fields = {f"PVDR_{k.upper()}": k for k in Settings.model_fields}
    assert set(replica["environment"]) <= set(fields)
    settings = Settings(**{fields[k]: _interpolated(v) for k, v in replica["environment"].items()})
    assert not settings.auto_migrate
    url = make_url(settings.database_url)
    assert (url.drivername, url.host, url.port) == ("postgresql+psycopg", "postgres", 5432)
    pg_env = {k: _interpolated(v) for k, v in pg["environment"].items()}
    assert (url.username, url.password, url.database) == (
        pg_env["POSTGRES_USER"],
        pg_env["POSTGRES_PASSWORD"],
        pg_env["POSTGRES_DB"],
    )
    assert migrate["environment"]["PVDR_DATABASE_URL"] == replica["environment"]["PVDR_DATABASE_URL"]
    assert _commands(compose)["migrate"] == ["pvdr", "db", "upgrade"]
    assert migrate["depends_on"]["postgres"]["condition"] == "service_healthy"
    assert replica["depends_on"]["migrate"]["condition"] == "service_completed_successfully"
    for name in ("migrate", "controller-pg"):
        assert services[name]["build"]["target"] == "controller"
    # the controller image (requirements/controller.lock) holds the PostgreSQL driver
    assert re.search(r"^psycopg==", (ROOT / "requirements" / "controller.lock").read_text(), re.M)


def _stages(text: str) -> dict[str, str]:
    """Dockerfile text of each named stage (``FROM ... AS name`` up to the next ``FROM``)."""
    parts = re.split(r"^(?=FROM )", text, flags=re.M)
    out = {}
    for part in parts:
        m = re.match(r"FROM \S+ AS (\S+)", part)
        if m:
            out[m.group(1)] = part
    return out


def _healthcheck(stage: str) -> list[str]:
    """The exec-form ``HEALTHCHECK ... CMD [...]`` of a stage, as its argument list."""
    joined = stage.replace("\\\n", " ")
    m = re.search(r"^HEALTHCHECK .*?CMD (\[.*\])\s*$", joined, re.M)
    assert m, "no HEALTHCHECK in exec form"
    return json.loads(m.group(1))


def test_healthcheck(compose):
    """The controller image asks /healthz on the port the compose service serves on."""
    test = _healthcheck(_stages(DOCKERFILE.read_text())["controller"])
    assert test[:2] == ["python", "-c"]
    code = test[2]
    port = _option(_commands(compose)["controller"], "--port")
    assert f"127.0.0.1:{port}/healthz" in code
    compile(code, "<healthcheck>", "exec")


class _Health(BaseHTTPRequestHandler):
    status = 200

    def do_GET(self) -> None:
        self.send_response(self.status if self.path == "/healthz" else 404)
        self.end_headers()
        self.wfile.write(b'{"status": "ok"}')

    def log_message(self, *args: object) -> None:
        pass


@pytest.mark.parametrize("status, exit_code", [(200, 0), (503, 1)])
def test_healthcheck_command_runs(compose, status, exit_code):
    """The healthcheck one-liner exits 0 on a 200 from /healthz, non-zero otherwise (local stub server)."""
    code = _healthcheck(_stages(DOCKERFILE.read_text())["controller"])[2]
    handler = type("Handler", (_Health,), {"status": status})
    server = HTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        port = server.server_address[1]
        local = code.replace("127.0.0.1:8000", f"127.0.0.1:{port}")
        done = subprocess.run([sys.executable, "-c", local], capture_output=True, timeout=30)
        assert (done.returncode == 0) == (exit_code == 0), done.stderr
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5.0)


def test_dockerfile_targets(compose):
    """Two runtime targets, each installed from its hashed lock file, each with a health check."""
    stages = _stages(DOCKERFILE.read_text())
    assert {"controller", "simulator"} <= set(stages)
    for name in ("controller", "simulator"):
        assert compose["services"][name]["build"]["target"] == name
        _healthcheck(stages[name])
        builder = stages[f"build-{name}"]
        lock = f"requirements/{name}.lock"
        assert re.search(rf"^COPY {lock} ", builder, re.M), name
        assert f"--require-hashes -r /tmp/{name}.lock" in builder, name
        assert "COPY --from=source /src /src" in builder, name
        assert re.search(r"pip install --no-deps /src", builder), name
        assert f"--from=build-{name} " in stages[name], name
    for package in ("controller", "api", "pvdr"):  # what [tool.setuptools.packages.find] includes
        assert re.search(rf"^COPY {package} ", stages["source"], re.M), package
    # the simulator's code stays out of the controller image, the service's CMD is `pvdr serve`
    assert "rm -rf /opt/venv/lib/python3.11/site-packages/plant_sim" in stages["build-controller"]
    assert re.search(r'^CMD \["pvdr", "serve"', stages["controller"], re.M)
