"""Start and stop ``pvdr serve`` for the benchmarks (loopback only).

Shared by ``benchmarks/api_load.py`` and ``benchmarks/closed_loop.py``: a fresh SQLite file with an admin
key, the service as a subprocess in its own session on a free 127.0.0.1 port, a health wait, and a stop
that terminates the whole process group (solver workers included).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from subprocess import Popen

from api.auth import ALL_FEEDERS, provision_key
from api.launch import free_port, launch_service, stop_service
from api.launch import wait_healthy as _wait_healthy


@dataclass
class Service:
    """A running ``pvdr serve``: its process, base URL, admin token and log file."""

    proc: Popen[bytes]
    base_url: str
    token: str
    log_path: Path


def start(tmp: Path, serve_args: list[str], env: dict[str, str] | None = None) -> Service:
    """Create the database and key under ``tmp``, start the service, return once it is running."""
    url = f"sqlite:///{tmp / 'bench.sqlite'}"
    _, token = provision_key(url, "admin", [ALL_FEEDERS], "bench")
    port = free_port()
    full_env = {"PVDR_DATABASE_URL": url, "PVDR_LOG_LEVEL": "WARNING", **(env or {})}
    log_path = tmp / "server.log"
    proc = launch_service(port, log_path, serve_args, full_env)
    return Service(proc, f"http://127.0.0.1:{port}", token, log_path)


def wait_healthy(service: Service, timeout_s: float = 60.0) -> None:
    """Poll ``/healthz`` until it answers 200; raise if the process exits or the time runs out."""
    _wait_healthy(service.base_url, service.proc, timeout_s)


def stop(service: Service) -> None:
    """Terminate the service's process group (SIGTERM, then SIGKILL after 10 s)."""
    stop_service(service.proc)
