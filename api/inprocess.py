"""The service in-process, two ways: through its HTTP app without a socket, or its service layer directly.

:func:`in_process_client` (``pvdr simulate`` without ``--controller-url``, tests): the app runs on an
in-memory SQLite database inside a :class:`fastapi.testclient.TestClient`, which *is* an ``httpx.Client``,
and the typed :class:`~api.client.ControllerClient` talks to it exactly as it would to a remote service.

:func:`direct_client` (the reproduction's many year-long runs): a :class:`DirectClient` with the same
methods calls the service layer and the solver pool directly (:func:`api.answer.answer_control`, the
route's own steps), without HTTP, JSON or the event-loop thread hops. Same answers, refusals as the same
:mod:`api.errors` exceptions; the request models are the caller's (validated when they were built).
"""

from __future__ import annotations

import asyncio
import datetime as dt
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from api import errors
from api.client import ControllerClient, FeederUpsert
from api.schemas import (
    ControlRequestCreate,
    ControlResponse,
    FeederCreate,
    FeederPublic,
    FeederUpdate,
    PlanPublic,
    PricesPublic,
    PricesPut,
)

T = TypeVar("T")

_BASE_SETTINGS: dict[str, object] = {
    "database_url": "sqlite://",
    "solver_executor": "thread",
    "solver_workers": 1,
    "log_level": "WARNING",
    "deadline_default_s": 30.0,
}


def _app(settings: dict[str, object]):  # type: ignore[no-untyped-def]
    from api.main import create_app
    from api.settings import Settings

    kw: dict[str, Any] = {**_BASE_SETTINGS, **settings}  # validated by Settings
    return create_app(Settings(**kw))


@contextmanager
def in_process_client(**settings: object) -> Iterator[ControllerClient]:
    """A :class:`ControllerClient` bound to a fresh in-process app with an admin token.

    Parameters
    ----------
    **settings : overrides of :class:`api.settings.Settings` (default: in-memory SQLite, thread pool,
        30 s default deadline).
    """
    import warnings

    with warnings.catch_warnings():
        # Starlette suggests httpx2 for its TestClient; we need it to stay an httpx.Client.
        warnings.filterwarnings("ignore", message=".*starlette.testclient.*")
        from fastapi.testclient import TestClient

    from api.auth import ALL_FEEDERS, create_api_key

    app = _app(settings)
    _, token = create_api_key(app.state.service.factory, "admin", [ALL_FEEDERS], "in-process simulator")
    with TestClient(app) as http:
        yield ControllerClient(http, token)


class DirectClient(FeederUpsert):
    """The plant-facing methods of :class:`ControllerClient`, answered by the service layer in this thread.

    Build it with :func:`direct_client`. Errors: :class:`api.errors.ApiError` subclasses by status, as the
    HTTP client raises them (no transport errors can happen).
    """

    def __init__(self, app: Any) -> None:
        from api.solver_runner import default_solve

        self._service = app.state.service
        self._runner = app.state.runner
        self._settings = app.state.settings
        self._solve_fn = default_solve
        self._loop = asyncio.new_event_loop()
        self._runner.start()
        #: ``True`` when the last control answer was a replay of a stored one.
        self.last_replayed = False

    def close(self) -> None:
        self._runner.close()
        self._loop.close()

    @staticmethod
    def _call(fn: Callable[..., T], *args: Any) -> T:
        from api.problems import ServiceError

        try:
            return fn(*args)
        except ServiceError as exc:
            cls = errors.BY_STATUS.get(exc.status, errors.ApiError)
            issues = [errors.Issue(p, d) for p, d in exc.issues]
            raise cls(exc.status, exc.title, exc.detail, issues) from exc

    # ------------------------------------------------------------------------------------------ feeders
    def register_feeder(self, feeder: FeederCreate) -> FeederPublic:
        return self._call(self._service.create_feeder, feeder)

    def update_feeder(self, feeder_id: str, config: FeederUpdate) -> FeederPublic:
        return self._call(self._service.update_feeder, feeder_id, config)

    def get_feeder(self, feeder_id: str) -> FeederPublic:
        return self._call(self._service.get_feeder, feeder_id)

    # ------------------------------------------------------------------------------------------ prices
    def put_prices(self, feeder_id: str, day: dt.date, price_eur_per_mwh: list[float]) -> PricesPublic:
        body = PricesPut(price_eur_per_mwh=list(price_eur_per_mwh))
        return self._call(self._service.put_prices, feeder_id, day, body)

    def get_prices(self, feeder_id: str, day: dt.date) -> PricesPublic:
        return self._call(self._service.get_prices, feeder_id, day)

    # ------------------------------------------------------------------------------------------ control
    def control(
        self, feeder_id: str, request: ControlRequestCreate, idempotency_key: str | None = None
    ) -> ControlResponse:
        """Answer the hourly control request (same default Idempotency-Key as the HTTP client)."""
        from api.answer import answer_control

        key = idempotency_key or f"{feeder_id}@{request.interval_start.astimezone(dt.UTC).isoformat()}"
        coro = answer_control(
            self._service,
            self._runner,
            self._solve_fn,
            self._settings.solver_time_fraction,
            feeder_id,
            request,
            key,
        )
        ans = self._call(self._loop.run_until_complete, coro)
        self.last_replayed = ans.replayed
        return ans.response

    def get_plan(self, feeder_id: str) -> PlanPublic:
        return self._call(self._service.get_plan, feeder_id)


@contextmanager
def direct_client(**settings: object) -> Iterator[DirectClient]:
    """A :class:`DirectClient` on a fresh service (in-memory SQLite, command log off by default).

    Parameters
    ----------
    **settings : overrides of :class:`api.settings.Settings` (as :func:`in_process_client`, plus
        ``command_log=False``).
    """
    app = _app({"command_log": False, **settings})
    client = DirectClient(app)
    try:
        yield client
    finally:
        client.close()
        app.state.engine.dispose()
