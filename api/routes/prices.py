"""Prices: the day's hourly spot prices of a feeder [EUR/MWh]."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path

from api.deps import ReadableFeeder, ServiceDep, WritableFeeder
from api.problems import problem_responses
from api.schemas import IsoDate, PricesPublic, PricesPut

router = APIRouter(prefix="/v1/feeders/{feeder_id}/prices", tags=["prices"])

DatePath = Annotated[
    IsoDate,
    Path(description="Local (standard-time) date of the feeder, YYYY-MM-DD, from 1970-01-01 to 2199-12-31."),
]


@router.put(
    "/{date}",
    response_model=PricesPublic,
    summary="Store the day's 24 hourly spot prices",
    responses=problem_responses(400, 401, 403, 404, 413, 415, 422),
)
def put_prices(
    feeder_id: WritableFeeder, date: DatePath, body: PricesPut, service: ServiceDep
) -> PricesPublic:
    return service.put_prices(feeder_id, date, body)


@router.get(
    "/{date}",
    response_model=PricesPublic,
    summary="The day's stored spot prices",
    responses=problem_responses(401, 403, 404, 422),
)
def get_prices(feeder_id: ReadableFeeder, date: DatePath, service: ServiceDep) -> PricesPublic:
    return service.get_prices(feeder_id, date)
