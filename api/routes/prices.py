"""Prices: the day's hourly spot prices of a feeder [EUR/MWh]."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path

from api.deps import ReadableFeeder, ServiceDep, WritableFeeder
from api.routes.contract import FEEDER_403, FEEDER_PATH_422, link, operation
from api.schemas import IsoDate, PricesPublic, PricesPut

router = APIRouter(prefix="/v1/feeders/{feeder_id}/prices", tags=["prices"])

DatePath = Annotated[
    IsoDate,
    Path(
        description="Local (standard-time) date of the feeder, YYYY-MM-DD, from 1970-01-01 to 2199-12-31.",
        examples=["2026-06-01"],
    ),
]

_DATE_422 = "`date` not YYYY-MM-DD or outside 1970-01-01..2199-12-31."


@router.put(
    "/{date}",
    response_model=PricesPublic,
    **operation(
        "Store the day's 24 hourly spot prices",
        "Stores (or replaces) the spot prices of the feeder's local standard-time day `date`, one per hour "
        "0..23 [EUR/MWh]; the control requests of that day are solved with them. A control request for a "
        "day without prices is still answered (201) by the fallback chain, with a warning.",
        "write",
        {
            400: "",
            403: FEEDER_403,
            404: "No feeder with this id is registered.",
            413: "",
            415: "",
            422: f"{FEEDER_PATH_422} {_DATE_422} Not 24 prices, or a price outside -1e4..1e5 EUR/MWh.",
            503: "",
        },
        responses={
            200: {
                "description": "Stored: the day's prices",
                "links": {
                    "GetPrices": link(
                        "get_prices",
                        "Read them back",
                        feeder_id="$response.body#/feeder_id",
                        date="$response.body#/date",
                    )
                },
            }
        },
    ),
)
def put_prices(
    feeder_id: WritableFeeder, date: DatePath, body: PricesPut, service: ServiceDep
) -> PricesPublic:
    return service.put_prices(feeder_id, date, body)


@router.get(
    "/{date}",
    response_model=PricesPublic,
    **operation(
        "The day's stored spot prices",
        "The spot prices stored for the feeder's local standard-time day `date` and when they were stored.",
        "read",
        {
            403: FEEDER_403,
            404: "No feeder with this id is registered, or no prices are stored for `date`.",
            422: f"{FEEDER_PATH_422} {_DATE_422}",
            503: "",
        },
    ),
)
def get_prices(feeder_id: ReadableFeeder, date: DatePath, service: ServiceDep) -> PricesPublic:
    return service.get_prices(feeder_id, date)
