"""Start and stop ``pvdr serve`` for the benchmarks (loopback only).

Shared by ``benchmarks/api_load.py`` and ``benchmarks/closed_loop.py``: a fresh SQLite file with an admin
key, the service as a subprocess in its own session on a free 127.0.0.1 port, a health wait, and a stop
that terminates the whole process group (solver workers included).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import httpx

from api.auth import ALL_FEEDERS, provision_key


@dataclass
class Service:
    """A running ``pvdr serve``: its process, base URL, admin token and log file."""

    proc: subprocess.Popen
    base_url: str
    token: str
    log_path: Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start(tmp: Path, serve_args: list[str], env: dict[str, str] | None = None) -> Service:
    """Create the database and key under ``tmp``, start the service, return once it is running."""
    url = f"sqlite:///{tmp / 'bench.sqlite'}"
    _, token = provision_key(url, "admin", [ALL_FEEDERS], "bench")
    port = free_port()
    pvdr = Path(sys.executable).with_name("pvdr")
    cmd = [str(pvdr) if pvdr.exists() else "pvdr", "serve", "--host", "127.0.0.1", "--port", str(port)]
    full_env = {**os.environ, "PVDR_DATABASE_URL": url, "PVDR_LOG_LEVEL": "WARNING", **(env or {})}
    log_path = tmp / "server.log"
    with log_path.open("wb") as log:
        proc = subprocess.Popen(
            cmd + serve_args, env=full_env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
    return Service(proc, f"http://127.0.0.1:{port}", token, log_path)


def wait_healthy(service: Service, timeout_s: float = 60.0) -> None:
    """Poll ``/healthz`` until it answers 200; raise if the process exits or the time runs out."""
    t_end = time.monotonic() + timeout_s
    with httpx.Client(base_url=service.base_url, timeout=2.0) as http:
        while True:
            try:
                if http.get("/healthz").status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            if service.proc.poll() is not None:
                raise RuntimeError(f"pvdr serve exited with {service.proc.returncode}")
            if time.monotonic() > t_end:
                raise RuntimeError("pvdr serve did not become healthy")
            time.sleep(0.1)


def stop(service: Service) -> None:
    """Terminate the service's process group (SIGTERM, then SIGKILL after 10 s)."""
    proc = service.proc
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5.0)
