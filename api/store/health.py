"""Storage health: which errors are storage failures, the last one seen, and the readiness probe.

A storage failure is an error of the database or of the disk under it: SQLAlchemy's ``DatabaseError``
(``OperationalError`` among them: disk full, read-only database, lost connection) except
``IntegrityError`` (a constraint, the caller's or the code's mistake), and an ``OSError`` other than a
network error or a timeout. The service answers them with 503 and ``Retry-After``; readiness stays
"not ready" for :data:`RETRY_AFTER_S` after the last one and while a write transaction fails.
"""

from __future__ import annotations

import datetime as dt
import threading
import time
from dataclasses import dataclass

from sqlalchemy import text
from sqlalchemy.exc import DatabaseError, DBAPIError, IntegrityError
from sqlalchemy.orm import Session, sessionmaker

#: Seconds a client is asked to wait after a storage failure, and readiness stays "not ready" [s].
RETRY_AFTER_S = 10

#: A write that changes nothing: the database must grant a write transaction on the feeders table.
_WRITE_PROBE = text("UPDATE feeders SET config_version = config_version WHERE 1 = 0")


def is_storage_failure(exc: BaseException) -> bool:
    """Whether ``exc`` is a failure of the database or the disk (see the module docstring)."""
    if isinstance(exc, IntegrityError):
        return False
    if isinstance(exc, DatabaseError):
        return True
    return isinstance(exc, OSError) and not isinstance(exc, ConnectionError | TimeoutError)


def describe(exc: BaseException) -> str:
    """A one-line reason without SQL or parameters, e.g. ``OperationalError: database or disk is full``."""
    cause = exc.orig if isinstance(exc, DBAPIError) and exc.orig is not None else exc
    msg = cause.strerror if isinstance(cause, OSError) and cause.strerror else str(cause)
    first = msg.splitlines()[0] if msg else ""
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


@dataclass(frozen=True)
class StorageFailure:
    """One storage failure: its reason, when it happened (UTC) and its monotonic time [s]."""

    reason: str
    at: dt.datetime
    monotonic_s: float


class StorageHealth:
    """The last storage failure of a service, and the readiness check of its database.

    Parameters
    ----------
    hold_s : how long after a failure :meth:`problem` reports it [s].
    """

    def __init__(self, hold_s: float = RETRY_AFTER_S):
        self.hold_s = hold_s
        self._lock = threading.Lock()
        self._last: StorageFailure | None = None

    def record(self, exc: BaseException) -> StorageFailure:
        """Remember ``exc`` as the last storage failure."""
        failure = StorageFailure(describe(exc), dt.datetime.now(dt.UTC), time.monotonic())
        with self._lock:
            self._last = failure
        return failure

    def problem(self, factory: sessionmaker[Session]) -> str | None:
        """``None`` when the database grants a write transaction and no failure is recent; else why not."""
        try:
            with factory() as session, session.begin():
                session.execute(_WRITE_PROBE)
        except Exception as exc:  # noqa: BLE001 - readiness reports any database failure
            return f"write transaction failed: {describe(exc)}"
        last = self._last
        if last is not None and time.monotonic() - last.monotonic_s < self.hold_s:
            return f"storage failure at {last.at.isoformat(timespec='seconds')}: {last.reason}"
        return None
