"""A throwaway PostgreSQL cluster for the tests: initdb in a temporary directory, one loopback port.

Found on ``PATH`` or under ``/usr/lib/postgresql/<version>/bin``. initdb refuses to run as root, so as root
the cluster's files belong to the ``postgres`` user (``nobody`` if there is none) and every PostgreSQL
program runs as that user (``runuser``). Durability is switched off (``fsync=off``): the data lives as
long as the test session. The server's time zone is not UTC, so timestamps that depend on it show up.
"""

from __future__ import annotations

import glob
import itertools
import os
import pwd
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from api.launch import free_port

#: Time zone of the test server's sessions (not UTC, on purpose).
SERVER_TIMEZONE = "America/New_York"


def find_bindir() -> Path | None:
    """The directory of ``initdb`` and ``pg_ctl``, or ``None`` where PostgreSQL is not installed."""
    on_path = shutil.which("initdb")
    candidates = [Path(on_path).resolve().parent] if on_path else []
    candidates += [Path(p) for p in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True)]
    return next((d for d in candidates if (d / "initdb").exists() and (d / "pg_ctl").exists()), None)


def missing() -> str | None:
    """Why no cluster can be started here (no PostgreSQL programs, no psycopg), ``None`` if one can."""
    if find_bindir() is None:
        return "no PostgreSQL (initdb) on PATH or in /usr/lib/postgresql/*/bin"
    try:
        import psycopg  # noqa: F401
    except ImportError:
        return "no psycopg (the extra postgres)"
    return None


def _run_as() -> tuple[list[str], int | None, int | None]:
    """Command prefix, uid and gid to run PostgreSQL's programs with (no prefix unless root)."""
    if os.geteuid() != 0:
        return [], None, None
    for name in ("postgres", "nobody"):
        try:
            user = pwd.getpwnam(name)
        except KeyError:
            continue
        return ["runuser", "-u", name, "--"], user.pw_uid, user.pw_gid
    raise RuntimeError("running as root and neither a 'postgres' nor a 'nobody' user exists for initdb")


@dataclass
class Cluster:
    """A running cluster: superuser ``postgres``, trust authentication on 127.0.0.1:``port``."""

    bindir: Path
    root: Path
    port: int
    prefix: list[str]
    _names: itertools.count = field(default_factory=itertools.count)

    @classmethod
    def start(cls, bindir: Path) -> Cluster:
        prefix, uid, gid = _run_as()
        # under /tmp as root: the user must reach the directory, and TMPDIR may be root's own
        root = Path(tempfile.mkdtemp(prefix="pvdr-pg-", dir="/tmp" if uid is not None else None))
        if uid is not None and gid is not None:
            os.chown(root, uid, gid)
        cluster = cls(bindir, root, free_port(), prefix)
        data = root / "data"
        cluster._run("initdb", "-D", str(data), "-U", "postgres", "--auth=trust", "-E", "UTF8", "--no-sync")
        opts = (
            f"-p {cluster.port} -c listen_addresses=127.0.0.1 -k {root} -c fsync=off "
            f"-c synchronous_commit=off -c full_page_writes=off -c max_connections=200 "
            f"-c timezone={SERVER_TIMEZONE}"
        )
        try:
            cluster._run("pg_ctl", "-D", str(data), "-l", str(root / "server.log"), "-w", "-o", opts, "start")
        except RuntimeError:
            shutil.rmtree(root, ignore_errors=True)
            raise
        return cluster

    def _run(self, program: str, *args: str) -> None:
        done = subprocess.run(
            [*self.prefix, str(self.bindir / program), *args], capture_output=True, text=True, timeout=120
        )
        if done.returncode != 0:
            log = self.root / "server.log"
            tail = log.read_text()[-2000:] if log.exists() else ""
            raise RuntimeError(f"{program} failed ({done.returncode}): {done.stderr[-2000:]}{tail}")

    def url(self, dbname: str = "postgres") -> str:
        """The SQLAlchemy URL of database ``dbname`` (psycopg 3 driver)."""
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/{dbname}"

    def create_database(self) -> str:
        """A new, empty database; its SQLAlchemy URL."""
        import psycopg

        name = f"t{next(self._names)}"
        with psycopg.connect(f"host=127.0.0.1 port={self.port} user=postgres dbname=postgres") as conn:
            conn.autocommit = True
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def stop(self) -> None:
        """Stop the server at once and remove its files."""
        try:
            self._run("pg_ctl", "-D", str(self.root / "data"), "-m", "immediate", "-w", "stop")
        finally:
            shutil.rmtree(self.root, ignore_errors=True)
