"""Feeders: register (admin), read, list and update (write) a feeder's controller configuration."""

from __future__ import annotations

from fastapi import APIRouter, status

from api.auth import ALL_FEEDERS
from api.deps import (
    AdminPrincipal,
    LimitQuery,
    OffsetQuery,
    ReadableFeeder,
    ReadPrincipal,
    ServiceDep,
    WritableFeeder,
    check_feeder_access,
)
from api.routes.contract import FEEDER_403, FEEDER_PATH_422, link, operation
from api.schemas import FeederCreate, FeederPage, FeederPublic, FeederUpdate

router = APIRouter(prefix="/v1/feeders", tags=["feeders"])

_FEEDER_ID = "$response.body#/feeder_id"
_CONFIG_422 = (
    "Invalid configuration: a field of the wrong type or out of its bounds, an unknown field, an unknown "
    "IANA `timezone`, `p_min_kw >= p_max_kw`, a `draw_profile_kwh` not of 144 values, no EWH group, a "
    "group id repeated across `ewh_groups` and `pv_groups`; in the network section: a bus not connected to "
    "the slack bus, a repeated bus, a line to an unknown bus, a loop, a line of zero or negative "
    "impedance, a group at an unknown bus or at the slack bus, group or load shares not summing to 1, a "
    "feeder-aware `controller_mode` without `network` or without every group's `buses`, a `feeder_heads` "
    "entry at a bus that starts no outgoing feeder or with `p_min_kw >= p_max_kw`, mode `feeder_heads` "
    "without limits for every outgoing feeder, or `v_margin_pu >= v_rise_limit_pu`."
)
_CONFIG_TEXT = (
    "EWH groups (members, summed `p_rated_kw` and `soc_max_kwh`, a 144-value `draw_profile_kwh` per "
    "10-minute step of the local standard-time day), PV groups (`ramp` or `on_off`), the transformer "
    "limits `p_min_kw < p_max_kw`, the cost parameters and the IANA `timezone` whose standard time "
    "defines the controller day. Optionally the feeder's radial network (`network`: buses, lines with "
    "their impedances, the slack bus), where each group sits (`buses`), limits per outgoing feeder "
    "(`feeder_heads`) and the `controller_mode` that uses them."
)


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=FeederPublic,
    **operation(
        "Register a feeder",
        f"Registers the feeder `feeder_id` of the body with its controller configuration: {_CONFIG_TEXT} "
        "The answer (201) is the stored feeder at `config_version` 1. The admin token must be bound to "
        "the body's `feeder_id` (or to every feeder, `*`).",
        "admin",
        {
            400: "",
            403: "The token lacks the `admin` scope, or is not bound to the body's `feeder_id` (403 whether "
            "or not that feeder exists, never 409).",
            409: "A feeder with this `feeder_id` is already registered (replace its configuration with "
            "`PUT /v1/feeders/{feeder_id}`).",
            413: "",
            415: "",
            422: _CONFIG_422,
            503: "",
        },
        responses={
            201: {
                "description": "Registered: the stored feeder at config_version 1",
                "links": {
                    "GetFeeder": link("get_feeder", "Read the configuration", feeder_id=_FEEDER_ID),
                    "PutPrices": link("put_prices", "Store a day's prices", feeder_id=_FEEDER_ID),
                    "CreateControlRequest": link(
                        "create_control_request", "Send the hourly request", feeder_id=_FEEDER_ID
                    ),
                },
            }
        },
    ),
)
def create_feeder(body: FeederCreate, principal: AdminPrincipal, service: ServiceDep) -> FeederPublic:
    check_feeder_access(principal, body.feeder_id)
    return service.create_feeder(body)


@router.get(
    "",
    response_model=FeederPage,
    **operation(
        "List the feeders of the token",
        "The registered feeders the token is bound to (every feeder for `*`), by feeder id, `limit` per "
        "page from `offset`; `next_offset` is the next page's offset, `null` on the last page.",
        "read",
        {422: "`limit` outside 1..1000 or `offset` outside 0..1e9.", 503: ""},
    ),
)
def list_feeders(
    principal: ReadPrincipal,
    service: ServiceDep,
    limit: LimitQuery = 100,
    offset: OffsetQuery = 0,
) -> FeederPage:
    allowed = None if ALL_FEEDERS in principal.feeders else principal.feeders
    return service.list_feeders(allowed, limit, offset)


@router.get(
    "/{feeder_id}",
    response_model=FeederPublic,
    **operation(
        "A feeder's configuration",
        "The feeder's stored configuration with its `config_version` and creation and update times.",
        "read",
        {403: FEEDER_403, 404: "No feeder with this id is registered.", 422: FEEDER_PATH_422, 503: ""},
    ),
)
def get_feeder(feeder_id: ReadableFeeder, service: ServiceDep) -> FeederPublic:
    return service.get_feeder(feeder_id)


@router.put(
    "/{feeder_id}",
    response_model=FeederPublic,
    **operation(
        "Replace a feeder's configuration",
        f"Replaces the whole configuration ({_CONFIG_TEXT}) and increments `config_version`. Answers "
        "stored before keep their configuration; the next control request is solved with the new one, and "
        "a plan of an older configuration is not used as fallback.",
        "write",
        {
            400: "",
            403: FEEDER_403,
            404: "No feeder with this id is registered (register it with `POST /v1/feeders`).",
            413: "",
            415: "",
            422: f"{FEEDER_PATH_422} {_CONFIG_422}",
            503: "",
        },
    ),
)
def update_feeder(feeder_id: WritableFeeder, body: FeederUpdate, service: ServiceDep) -> FeederPublic:
    return service.update_feeder(feeder_id, body)
