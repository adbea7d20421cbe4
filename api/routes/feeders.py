"""Feeders: register (admin), read, list and update (write) a feeder's controller configuration."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, status

from api.auth import ALL_FEEDERS
from api.deps import (
    AdminPrincipal,
    ReadableFeeder,
    ReadPrincipal,
    ServiceDep,
    WritableFeeder,
    check_feeder_access,
)
from api.problems import problem_responses
from api.schemas import FeederCreate, FeederPage, FeederPublic, FeederUpdate

router = APIRouter(prefix="/v1/feeders", tags=["feeders"])


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=FeederPublic,
    summary="Register a feeder",
    responses=problem_responses(400, 401, 403, 409, 413, 415, 422),
)
def create_feeder(body: FeederCreate, principal: AdminPrincipal, service: ServiceDep) -> FeederPublic:
    check_feeder_access(principal, body.feeder_id)
    return service.create_feeder(body)


@router.get(
    "",
    response_model=FeederPage,
    summary="List the feeders of the token",
    responses=problem_responses(401, 403, 422),
)
def list_feeders(
    principal: ReadPrincipal,
    service: ServiceDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0,
) -> FeederPage:
    allowed = None if ALL_FEEDERS in principal.feeders else principal.feeders
    return service.list_feeders(allowed, limit, offset)


@router.get(
    "/{feeder_id}",
    response_model=FeederPublic,
    summary="A feeder's configuration",
    responses=problem_responses(401, 403, 404, 422),
)
def get_feeder(feeder_id: ReadableFeeder, service: ServiceDep) -> FeederPublic:
    return service.get_feeder(feeder_id)


@router.put(
    "/{feeder_id}",
    response_model=FeederPublic,
    summary="Replace a feeder's configuration",
    responses=problem_responses(400, 401, 403, 404, 413, 415, 422),
)
def update_feeder(feeder_id: WritableFeeder, body: FeederUpdate, service: ServiceDep) -> FeederPublic:
    return service.update_feeder(feeder_id, body)
