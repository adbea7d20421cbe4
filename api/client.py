"""Typed client of the controller service; it takes an ``httpx.Client`` (network, in-process app or mock).

Example::

    with httpx.Client(base_url="http://127.0.0.1:8000") as http:
        client = ControllerClient(http, token)
        answer = client.control(feeder_id, ControlRequestCreate(...))

The same code talks to a remote service, to the app in-process (``fastapi.testclient.TestClient`` is an
``httpx.Client``) or to ``httpx.MockTransport``. Connection errors and timeouts are retried with
exponential backoff; control requests are made idempotent by an ``Idempotency-Key`` (feeder + hour by
default) so retrying them is safe. Errors are raised from :mod:`api.errors`. No server imports here.
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Any, Protocol, TypeVar

import httpx
from pydantic import BaseModel, ValidationError

from api import errors
from api.errors import ServerError, TransportError
from api.schemas import (
    BusConfig,
    CommandPage,
    CommandRecord,
    ControlRequestCreate,
    ControlResponse,
    DrawForecast,
    EwhGroupConfig,
    EwhState,
    FeederCreate,
    FeederHeadConfig,
    FeederPage,
    FeederPublic,
    FeederUpdate,
    GroupAtBus,
    LineConfig,
    NetworkConfig,
    PlanPublic,
    PricesPublic,
    PricesPut,
    PvForecast,
    PvGroupConfig,
    UncertaintyRequest,
    unused_fields,
)

#: The request and answer types and the errors a plant needs besides :class:`ControllerApi`: the
#: controller interface is these names, whatever carries the requests (HTTP or the in-process service).
__all__ = [
    "BusConfig",
    "ClientFactory",
    "ControlRequestCreate",
    "ControlResponse",
    "ControllerApi",
    "ControllerClient",
    "DrawForecast",
    "EwhGroupConfig",
    "EwhState",
    "FeederCreate",
    "FeederHeadConfig",
    "FeederPublic",
    "FeederUpdate",
    "FeederUpsert",
    "GroupAtBus",
    "LineConfig",
    "NetworkConfig",
    "PlanPublic",
    "PricesPublic",
    "PvForecast",
    "PvGroupConfig",
    "ServerError",
    "TransportError",
    "UncertaintyRequest",
]

M = TypeVar("M", bound=BaseModel)


def _json(model: BaseModel, **dump: Any) -> bytes:
    """``model`` as a JSON request body, encoded by pydantic (``dump``: ``model_dump_json`` options).

    The same document as ``json.dumps(model.model_dump(mode="json", **dump))`` (every schema rejects NaN and
    infinity, the one place the two encoders differ), written by pydantic-core without the intermediate
    dicts; the hourly control request is about 100 kB at 00:00 (timings: docs/benchmarks.md, "Closed loop").
    """
    return model.model_dump_json(**dump).encode()


class ControllerApi(Protocol):
    """The operations a plant needs from the controller, over HTTP (:class:`ControllerClient`) or
    in-process (:class:`api.inprocess.DirectClient`); the closed loop and the studies are typed against it.

    Errors are :class:`api.errors.ApiError` subclasses by status; :class:`TransportError` when the service
    could not be reached (HTTP only), :class:`ServerError` on a 5xx.
    """

    def register_or_update_feeder(self, feeder: FeederCreate) -> FeederPublic:
        """Register ``feeder``, or replace its configuration if it exists."""
        ...

    def put_prices(self, feeder_id: str, day: dt.date, price_eur_per_mwh: list[float]) -> PricesPublic:
        """Store the day's 24 hourly spot prices [EUR/MWh] (local standard time)."""
        ...

    def control(
        self, feeder_id: str, request: ControlRequestCreate, idempotency_key: str | None = None
    ) -> ControlResponse:
        """The hourly control request; the answer holds the next hour's commands and the plan."""
        ...

    def get_plan(self, feeder_id: str) -> PlanPublic:
        """The feeder's newest plan."""
        ...


#: Opens a controller for a run and closes it afterwards: ``with factory() as client: ...``. Top-level
#: functions (e.g. :func:`api.inprocess.direct_client`) pickle by name, so a factory can travel to a
#: worker process with the task.
ClientFactory = Callable[[], AbstractContextManager[ControllerApi]]


class FeederUpsert:
    """``register_or_update_feeder`` for any client with ``register_feeder`` and ``update_feeder``."""

    def register_or_update_feeder(self, feeder: FeederCreate) -> FeederPublic:
        """Register ``feeder``; if it exists already, replace its configuration (PUT) instead."""
        try:
            return self.register_feeder(feeder)  # type: ignore[attr-defined]
        except errors.ConflictError:
            config = FeederUpdate.model_validate(feeder.model_dump(mode="json", exclude={"feeder_id"}))
            return self.update_feeder(feeder.feeder_id, config)  # type: ignore[attr-defined]


class ControllerClient(FeederUpsert):
    """Typed methods for every resource of the service.

    Parameters
    ----------
    http : the ``httpx.Client`` to send through (its ``base_url`` points at the service).
    token : bearer token (``pvdr api-key create``); never logged.
    retries : extra attempts after a connection error or timeout.
    backoff_s : first retry delay, doubled each attempt [s].
    timeout_s : per-request timeout [s]; ``None`` (default) keeps the ``httpx.Client``'s.
    """

    def __init__(
        self,
        http: httpx.Client,
        token: str,
        *,
        retries: int = 3,
        backoff_s: float = 0.2,
        timeout_s: float | None = None,
    ) -> None:
        self._http = http
        self._headers = {"Authorization": f"Bearer {token}", "Accept": "application/json"}
        self.retries = retries
        self.backoff_s = backoff_s
        self.timeout_s = timeout_s
        #: ``True`` when the last control answer was a replay of a stored one.
        self.last_replayed = False

    # ------------------------------------------------------------------------------------------ transport
    def _request(
        self,
        method: str,
        path: str,
        *,
        body: bytes | None = None,
        params: dict[str, Any] | None = None,
        headers: dict[str, str] | None = None,
    ) -> httpx.Response:
        """One call with retries; ``body`` is a JSON document already encoded (see :func:`_json`)."""
        hdrs = {**self._headers, **(headers or {})}
        kwargs: dict[str, Any] = {"headers": hdrs, "params": params}
        if body is not None:
            hdrs["Content-Type"] = "application/json"
            kwargs["content"] = body
        if self.timeout_s is not None:
            kwargs["timeout"] = self.timeout_s
        delay = self.backoff_s
        for attempt in range(self.retries + 1):
            try:
                response = self._http.request(method, path, **kwargs)
            except (
                # Connection refused/reset, read/write failures and timeouts: every request is safe to
                # repeat (GET/PUT are idempotent, control requests carry an Idempotency-Key).
                httpx.NetworkError,
                httpx.TimeoutException,
                httpx.RemoteProtocolError,
            ) as exc:
                if attempt >= self.retries:
                    raise errors.TransportError(f"{method} {path}: {type(exc).__name__}: {exc}") from exc
                time.sleep(delay)
                delay *= 2.0
                continue
            except httpx.HTTPError as exc:
                raise errors.TransportError(f"{method} {path}: {type(exc).__name__}: {exc}") from exc
            if response.status_code >= 400:
                raise self._api_error(response)
            return response
        raise errors.TransportError(f"{method} {path}: no attempt made")  # pragma: no cover

    @staticmethod
    def _api_error(response: httpx.Response) -> errors.ApiError:
        status = response.status_code
        try:
            body = response.json()
        except ValueError:
            body = {}
        if not isinstance(body, dict):
            body = {}
        issues = [
            errors.Issue(str(i.get("pointer", "")), str(i.get("detail", "")))
            for i in body.get("errors", [])
            if isinstance(i, dict)
        ]
        cls = errors.BY_STATUS.get(status, errors.ServerError if status >= 500 else errors.ApiError)
        title = str(body.get("title") or response.reason_phrase or "error")
        detail = body.get("detail")
        return cls(status, title, str(detail) if detail is not None else None, issues)

    @staticmethod
    def _parse(model: type[M], response: httpx.Response) -> M:
        try:
            return model.model_validate_json(response.content)
        except ValidationError as exc:
            raise errors.ResponseFormatError(f"response is not a valid {model.__name__}: {exc}") from exc

    # ------------------------------------------------------------------------------------------ feeders
    def register_feeder(self, feeder: FeederCreate) -> FeederPublic:
        r = self._request("POST", "/v1/feeders", body=_json(feeder))
        return self._parse(FeederPublic, r)

    def update_feeder(self, feeder_id: str, config: FeederUpdate) -> FeederPublic:
        r = self._request("PUT", f"/v1/feeders/{feeder_id}", body=_json(config))
        return self._parse(FeederPublic, r)

    def get_feeder(self, feeder_id: str) -> FeederPublic:
        return self._parse(FeederPublic, self._request("GET", f"/v1/feeders/{feeder_id}"))

    def list_feeders(self, limit: int = 100, offset: int = 0) -> FeederPage:
        r = self._request("GET", "/v1/feeders", params={"limit": limit, "offset": offset})
        return self._parse(FeederPage, r)

    # ------------------------------------------------------------------------------------------ prices
    def put_prices(self, feeder_id: str, day: dt.date, price_eur_per_mwh: list[float]) -> PricesPublic:
        body = _json(PricesPut(price_eur_per_mwh=list(price_eur_per_mwh)))
        r = self._request("PUT", f"/v1/feeders/{feeder_id}/prices/{day.isoformat()}", body=body)
        return self._parse(PricesPublic, r)

    def get_prices(self, feeder_id: str, day: dt.date) -> PricesPublic:
        r = self._request("GET", f"/v1/feeders/{feeder_id}/prices/{day.isoformat()}")
        return self._parse(PricesPublic, r)

    # ------------------------------------------------------------------------------------------ control
    def control(
        self, feeder_id: str, request: ControlRequestCreate, idempotency_key: str | None = None
    ) -> ControlResponse:
        """Send the hourly control request; the answer holds the next hour's commands and the plan."""
        key = idempotency_key or f"{feeder_id}@{request.interval_start.astimezone(dt.UTC).isoformat()}"
        r = self._request(
            "POST",
            f"/v1/feeders/{feeder_id}/control-requests",
            # unused optional fields are left out, so a service that does not know them accepts the request
            body=_json(request, exclude_none=True, exclude=unused_fields(request)),
            headers={"Idempotency-Key": key},
        )
        self.last_replayed = r.headers.get("Idempotent-Replayed") == "true"
        return self._parse(ControlResponse, r)

    def get_plan(self, feeder_id: str) -> PlanPublic:
        return self._parse(PlanPublic, self._request("GET", f"/v1/feeders/{feeder_id}/plan"))

    def list_commands(
        self,
        feeder_id: str,
        start: dt.datetime | None = None,
        end: dt.datetime | None = None,
        limit: int = 100,
        offset: int = 0,
    ) -> CommandPage:
        params: dict[str, Any] = {"limit": limit, "offset": offset}
        if start is not None:
            params["start"] = start.isoformat()
        if end is not None:
            params["end"] = end.isoformat()
        r = self._request("GET", f"/v1/feeders/{feeder_id}/commands", params=params)
        return self._parse(CommandPage, r)

    def iter_commands(
        self,
        feeder_id: str,
        start: dt.datetime | None = None,
        end: dt.datetime | None = None,
        page_size: int = 500,
    ) -> Iterator[CommandRecord]:
        """Every command in ``[start, end)``, following the pages."""
        offset: int | None = 0
        while offset is not None:
            page = self.list_commands(feeder_id, start, end, limit=page_size, offset=offset)
            yield from page.items
            offset = page.next_offset

    def healthy(self) -> bool:
        """``True`` when ``/healthz`` answers 200 (no retries, no exception)."""
        try:
            if self.timeout_s is None:
                return self._http.get("/healthz").status_code == 200
            return self._http.get("/healthz", timeout=self.timeout_s).status_code == 200
        except httpx.HTTPError:
            return False
