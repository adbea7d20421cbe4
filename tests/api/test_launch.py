"""api.launch: the one way to start, wait for and stop ``pvdr serve`` (the real service runs in the
multi-process tests; here the health wait against a stub and a dead process)."""

from __future__ import annotations

import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, HTTPServer

import pytest

from api.launch import free_port, stop_service, wait_healthy


class _Healthy(BaseHTTPRequestHandler):
    def do_GET(self) -> None:
        self.send_response(200 if self.path == "/healthz" else 404)
        self.end_headers()

    def log_message(self, *args: object) -> None:
        pass


def test_wait_healthy_returns_once_healthz_answers_200():
    server = HTTPServer(("127.0.0.1", 0), _Healthy)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        seconds = wait_healthy(f"http://127.0.0.1:{server.server_address[1]}", timeout_s=5.0)
        assert 0.0 <= seconds < 5.0
    finally:
        server.shutdown()
        server.server_close()


def test_wait_healthy_fails_at_once_when_the_process_exits():
    proc = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    proc.wait(10.0)
    with pytest.raises(RuntimeError, match="exited with code 3"):
        wait_healthy(f"http://127.0.0.1:{free_port()}", proc, timeout_s=30.0)


def test_wait_healthy_gives_up_after_its_timeout():
    with pytest.raises(RuntimeError, match=r"within 0\.3 s"):
        wait_healthy(f"http://127.0.0.1:{free_port()}", timeout_s=0.3, poll_s=0.05)


def test_stop_service_ends_the_process_group():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"], start_new_session=True)
    stop_service(proc, grace_s=5.0)
    assert proc.returncode is not None
