"""API keys: list, create and revoke (admin). A bound admin key manages only keys within its binding."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, status

from api.auth import ALL_FEEDERS, Principal, new_api_key
from api.clock import now_utc
from api.deps import AdminPrincipal, LimitQuery, OffsetQuery, ServiceDep
from api.problems import InvalidInput
from api.routes.contract import operation
from api.schemas import ApiKeyCreate, ApiKeyCreated, ApiKeyPage, ApiKeyPublic
from api.store.api_keys import ApiKeyStore, key_feeders, key_public

router = APIRouter(prefix="/v1/api-keys", tags=["api-keys"])

KeyIdPath = Annotated[
    str,
    Path(
        pattern=r"^[0-9a-f]{1,32}$",
        description="Key id (the token's middle part).",
        examples=["2f8a051a9c7c5135"],
    ),
]


def _check_binding(principal: Principal, feeders: list[str], what: str) -> None:
    if not principal.may_manage(feeders):
        raise HTTPException(status.HTTP_403_FORBIDDEN, f"{what} is not within this token's feeders")


@router.get(
    "",
    response_model=ApiKeyPage,
    **operation(
        "List the API keys within the token's feeders",
        "The stored API keys, oldest first, `limit` per page from `offset`: id, scope, feeders, label, "
        "creation, expiry and revocation, never the token or its digest. A token bound to some feeders sees "
        "only the keys whose feeders are all within its binding (never a `*` key).",
        "admin",
        {422: "`limit` outside 1..1000 or `offset` outside 0..1e9.", 503: ""},
    ),
)
def list_api_keys(
    principal: AdminPrincipal,
    service: ServiceDep,
    limit: LimitQuery = 100,
    offset: OffsetQuery = 0,
) -> ApiKeyPage:
    with service.factory() as session:
        rows = [r for r in ApiKeyStore(session).all() if principal.may_manage(key_feeders(r))]
    items = [key_public(r) for r in rows[offset : offset + limit]]
    end = offset + len(items)
    return ApiKeyPage(
        items=items, total=len(rows), limit=limit, offset=offset, next_offset=end if end < len(rows) else None
    )


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=ApiKeyCreated,
    **operation(
        "Create an API key; the answer holds its token, shown this once",
        "Stores a new key with its scope, feeders, label and optional expiry (`expires_at`, in the future) "
        "and answers 201 with its bearer token; only the token's SHA-256 digest is stored.",
        "admin",
        {
            400: "",
            403: "The token lacks the `admin` scope, or the new key's feeders are not all within the "
            "token's binding.",
            413: "",
            415: "",
            422: "A field is invalid: an unknown scope, no feeder, a feeder id outside the pattern, an "
            "expiry in the past or outside the time range.",
            503: "",
        },
    ),
)
def create_api_key(body: ApiKeyCreate, principal: AdminPrincipal, service: ServiceDep) -> ApiKeyCreated:
    _check_binding(principal, body.feeders, "a key bound to these feeders")
    now = now_utc()
    if body.expires_at is not None and body.expires_at <= now:
        raise InvalidInput("the key would be expired", [("#/expires_at", "must lie in the future")])
    row, token = new_api_key(body.scope, body.feeders, body.name, body.expires_at, now)
    with service.factory() as session, session.begin():
        session.add(row)
    return ApiKeyCreated(**key_public(row).model_dump(), token=token)


@router.post(
    "/{key_id}/revoke",
    response_model=ApiKeyPublic,
    **operation(
        "Revoke an API key (it stays listed; revoking it again changes nothing)",
        "From now on the key authenticates no one (401); the answer is the key with `revoked_at`.",
        "admin",
        {
            403: "The token lacks the `admin` scope, or is bound to some feeders and the key is not within "
            "its binding (403 whether or not the key exists).",
            404: "No key with this `key_id` (for a token bound to every feeder).",
            422: "`key_id` outside the pattern.",
            503: "",
        },
    ),
)
def revoke_api_key(key_id: KeyIdPath, principal: AdminPrincipal, service: ServiceDep) -> ApiKeyPublic:
    with service.factory() as session, session.begin():
        store = ApiKeyStore(session)
        if ALL_FEEDERS in principal.feeders:
            row = store.require(key_id)
        else:  # 403 whether or not the key exists, so a bound token cannot probe key ids
            found = store.get(key_id)
            if found is None or not principal.may_manage(key_feeders(found)):
                raise HTTPException(
                    status.HTTP_403_FORBIDDEN, f"key {key_id!r} is not within this token's feeders"
                )
            row = found
        return key_public(store.revoke(row, now_utc()))
