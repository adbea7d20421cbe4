"""Start ``pvdr serve`` as a subprocess, wait until it is healthy, stop it: one way for every caller.

Used by ``pvdr demo``, the benchmarks and the multi-process tests. The service runs in its own session
(process group), so :func:`stop_service` also ends its solver workers; it listens on 127.0.0.1 only.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import httpx


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pvdr_command() -> list[str]:
    """The ``pvdr`` entry point next to this interpreter, or ``python -m pvdr`` where none is installed."""
    exe = Path(sys.executable).with_name("pvdr")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "pvdr"]


def launch_service(
    port: int,
    log_path: Path,
    args: Sequence[str] = (),
    env: Mapping[str, str] | None = None,
) -> subprocess.Popen[bytes]:
    """Start ``pvdr serve --host 127.0.0.1 --port PORT [args]`` in its own session.

    Parameters
    ----------
    port : the TCP port to listen on (e.g. :func:`free_port`).
    log_path : file the service's stdout and stderr are appended to.
    args : further options of ``pvdr serve`` (``--database-url``, ``--solver-executor`` ...).
    env : variables added to this process's environment (``PVDR_*`` settings).

    Returns
    -------
    subprocess.Popen
        The running process; wait for it with :func:`wait_healthy`, end it with :func:`stop_service`.
    """
    cmd = [*pvdr_command(), "serve", "--host", "127.0.0.1", "--port", str(port), *args]
    with Path(log_path).open("ab") as log:
        return subprocess.Popen(
            cmd,
            env={**os.environ, **(env or {})},
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


def wait_healthy(
    base_url: str,
    proc: subprocess.Popen[bytes] | None = None,
    timeout_s: float = 60.0,
    poll_s: float = 0.1,
) -> float:
    """Poll ``GET {base_url}/healthz`` until it answers 200.

    Parameters
    ----------
    base_url : e.g. ``http://127.0.0.1:8000``.
    proc : the service's process: if it exits first, fail at once instead of waiting out the time.
    timeout_s : how long to wait [s].
    poll_s : pause between attempts [s].

    Returns
    -------
    float
        Seconds until the first 200.

    Raises
    ------
    RuntimeError
        If the process exited (with its exit code) or the service did not answer 200 within ``timeout_s``.
    """
    t0 = time.monotonic()
    with httpx.Client(base_url=base_url, timeout=2.0) as http:
        while True:
            try:
                if http.get("/healthz").status_code == 200:
                    return time.monotonic() - t0
            except httpx.HTTPError:
                pass
            if proc is not None and proc.poll() is not None:
                raise RuntimeError(f"pvdr serve exited with code {proc.returncode} at start-up")
            if time.monotonic() - t0 > timeout_s:
                raise RuntimeError(f"pvdr serve did not become healthy within {timeout_s:g} s")
            time.sleep(poll_s)


def stop_service(proc: subprocess.Popen[bytes], grace_s: float = 10.0) -> None:
    """SIGTERM the service's process group, SIGKILL after ``grace_s`` seconds; wait for it."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5.0)


def kill_service(proc: subprocess.Popen[bytes]) -> None:
    """SIGKILL the service's process group at once (a crash, for tests) and wait for it."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10.0)
