"""Pydantic request/response models of the controller service (shared by the server and the typed client).

Conventions: RFC 3339 timestamps with offsets (``AwareDatetime``), ISO 8601 durations (``PT10M``), units in
field names, no NaN or infinite numbers anywhere, unknown fields rejected. Model families follow
``<Resource>Create`` (request), ``<Resource>Public`` (response). This module must not import server code.
"""

from __future__ import annotations

import datetime as dt
import re
from typing import Annotated, Literal
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from pydantic import (
    AfterValidator,
    AwareDatetime,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
)

#: Controller step [min] (the paper's 10 minutes), steps per day and per hour.
STEP_MIN = 10
STEPS_PER_DAY = 144
STEPS_PER_HOUR = 6

Identifier = Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$", examples=["feeder-1"])]

#: Bounds of the physical inputs: generous for any LV feeder, small enough for the solvers' arithmetic.
#: Any power of a group or of the feeder [kW] lies in [-P_ABS_MAX_KW, P_ABS_MAX_KW].
P_ABS_MAX_KW = 1e5
#: Any energy (storage capacity, SoC, draw per step) [kWh] lies in [0, E_MAX_KWH].
E_MAX_KWH = 1e6
#: Spot prices [EUR/MWh] lie in [PRICE_MIN_EUR_PER_MWH, PRICE_MAX_EUR_PER_MWH].
PRICE_MIN_EUR_PER_MWH = -1e4
PRICE_MAX_EUR_PER_MWH = 1e5
#: Shedding cost [EUR/kWh] (the spot-price cap per kWh) and switching penalty [EUR] caps.
C_SHED_MAX_EUR_PER_KWH = 100.0
C_SW_MAX_EUR = 1e4
#: Largest member (bus) index [-].
MEMBER_MAX = 2**31 - 1
#: Timestamps lie in [TIME_MIN_UTC, TIME_MAX_UTC) and dates in [TIME_MIN_UTC, TIME_MAX_UTC) by their day.
TIME_MIN_UTC = dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
TIME_MAX_UTC = dt.datetime(2200, 1, 1, tzinfo=dt.UTC)
TIME_RANGE_TEXT = "from 1970-01-01T00:00:00Z (inclusive) to 2200-01-01T00:00:00Z (exclusive)"

# JSON numbers only (booleans and strings are rejected; integers are accepted where a float is expected).
Kw = Annotated[float, Field(strict=True, ge=-P_ABS_MAX_KW, le=P_ABS_MAX_KW)]
NonNegKw = Annotated[float, Field(strict=True, ge=0.0, le=P_ABS_MAX_KW)]
PosKw = Annotated[float, Field(strict=True, gt=0.0, le=P_ABS_MAX_KW)]
NonNegKwh = Annotated[float, Field(strict=True, ge=0.0, le=E_MAX_KWH)]
PosKwh = Annotated[float, Field(strict=True, gt=0.0, le=E_MAX_KWH)]
PriceEurPerMwh = Annotated[float, Field(strict=True, ge=PRICE_MIN_EUR_PER_MWH, le=PRICE_MAX_EUR_PER_MWH)]
PosSeconds = Annotated[float, Field(strict=True, gt=0.0)]
MemberIndex = Annotated[int, Field(strict=True, ge=0, le=MEMBER_MAX)]
DayProfileKwh = Annotated[list[NonNegKwh], Field(min_length=STEPS_PER_DAY, max_length=STEPS_PER_DAY)]
HorizonKw = Annotated[list[NonNegKw], Field(min_length=1, max_length=STEPS_PER_DAY)]
HorizonKwh = Annotated[list[NonNegKwh], Field(min_length=1, max_length=STEPS_PER_DAY)]

_RFC3339_START = re.compile(r"^\d{4}-\d{2}-\d{2}[Tt ]\d{2}:\d{2}")
_ISO_DATE = re.compile(r"^\d{4}-\d{2}-\d{2}$")


def _rfc3339_text(value: object) -> object:
    """Only an RFC 3339 string (or a ``datetime``) is a timestamp; numbers are not."""
    if isinstance(value, dt.datetime) or (isinstance(value, str) and _RFC3339_START.match(value)):
        return value
    raise ValueError("must be an RFC 3339 date-time string with offset, e.g. 2026-06-01T08:00:00+01:00")


def _time_in_range(value: dt.datetime) -> dt.datetime:
    if not TIME_MIN_UTC <= value < TIME_MAX_UTC:
        raise ValueError(f"must be {TIME_RANGE_TEXT}")
    return value


def _iso_date_text(value: object) -> object:
    """Only an ISO 8601 ``YYYY-MM-DD`` string (or a ``date``) is a date; numbers are not."""
    if type(value) is dt.date or (isinstance(value, str) and _ISO_DATE.match(value)):
        return value
    raise ValueError("must be an ISO 8601 date YYYY-MM-DD")


def _date_in_range(value: dt.date) -> dt.date:
    if not TIME_MIN_UTC.date() <= value < TIME_MAX_UTC.date():
        raise ValueError("must be from 1970-01-01 to 2199-12-31")
    return value


#: An RFC 3339 timestamp with offset within the service's time range.
Timestamp = Annotated[AwareDatetime, BeforeValidator(_rfc3339_text), AfterValidator(_time_in_range)]
#: An ISO 8601 date (``YYYY-MM-DD``) from 1970-01-01 to 2199-12-31.
IsoDate = Annotated[dt.date, BeforeValidator(_iso_date_text), AfterValidator(_date_in_range)]

#: How a PV group is curtailed: ``ramp`` (continuous set-point) or ``on_off`` (switched off whole).
PvControlKind = Literal["ramp", "on_off"]
#: The kind of group a logged command is for.
GroupKind = Literal["ewh", "pv"]


class ApiModel(BaseModel):
    """Base of every schema: unknown fields are errors, NaN and infinity are rejected."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def _full_hour(value: dt.datetime) -> dt.datetime:
    if value.minute or value.second or value.microsecond:
        raise ValueError("must be on a full hour (minutes, seconds and fractions zero)")
    return value


FullHour = Annotated[Timestamp, AfterValidator(_full_hour)]


def iso_duration(minutes: int) -> str:
    """ISO 8601 duration of ``minutes`` [min], e.g. ``PT10M``, ``PT1H``, ``PT16H``, ``PT1H30M``."""
    h, m = divmod(int(minutes), 60)
    return "PT" + (f"{h}H" if h else "") + (f"{m}M" if m or not h else "")


# ---------------------------------------------------------------------------------------------- problems
class ProblemIssue(ApiModel):
    """One bad field: where (JSON Pointer into the request, RFC 6901) and what is wrong."""

    pointer: str = Field(examples=["#/p_load_forecast_kw/3"])
    detail: str


class Problem(ApiModel):
    """RFC 9457 problem details (``application/problem+json``)."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)

    type: str = "about:blank"
    title: str
    status: int = Field(ge=400, le=599)
    detail: str | None = None
    instance: str | None = None
    errors: list[ProblemIssue] = Field(default_factory=list)


# ---------------------------------------------------------------------------------------------- feeders
class EwhGroupConfig(ApiModel):
    """One controllable EWH group (one on/off signal for all members, paper III.B)."""

    group_id: Identifier
    members: list[MemberIndex] = Field(default_factory=list, max_length=10_000)
    p_rated_kw: PosKw = Field(description="Summed rated electric power of the members [kW].")
    soc_max_kwh: PosKwh = Field(description="Summed storage capacity [kWh].")
    draw_profile_kwh: DayProfileKwh = Field(
        description="Typical hot-water draw per 10-minute step over a day (144 values) [kWh]; the default "
        "draw forecast of a control request and the source of the terminal SoC requirement."
    )
    soc_terminal_min_kwh: NonNegKwh | None = Field(
        default=None,
        description="Minimum SoC at midnight [kWh]; default the first step of the draw profile (eq. 5).",
    )


class PvGroupConfig(ApiModel):
    """One PV group: ``ramp`` (individually controlled, continuous) or ``on_off`` (switched whole)."""

    group_id: Identifier
    members: list[MemberIndex] = Field(default_factory=list, max_length=10_000)
    p_rated_kw: NonNegKw = Field(description="Summed rated power of the members [kWp].")
    control: PvControlKind = "ramp"


class FeederConfig(ApiModel):
    """The controller configuration of one feeder."""

    name: str | None = Field(default=None, max_length=200)
    timezone: str = Field(
        default="Europe/Zurich",
        max_length=64,
        description="IANA time zone; the controller day is the zone's standard-time day (always 144 steps).",
    )
    p_min_kw: Kw = Field(description="Transformer backflow limit of eq. (1), usually negative [kW].")
    p_max_kw: Kw = Field(description="Transformer peak limit of eq. (1) [kW].")
    c_shed_eur_per_kwh: float = Field(
        default=0.342, strict=True, ge=0.0, le=C_SHED_MAX_EUR_PER_KWH, description="Cost of shed PV [EUR/kWh]"
    )
    c_sw_eur: float = Field(
        default=0.0,
        strict=True,
        ge=0.0,
        le=C_SW_MAX_EUR,
        description="Penalty per switching action of one group [EUR].",
    )
    ewh_groups: list[EwhGroupConfig] = Field(min_length=1, max_length=1000)
    pv_groups: list[PvGroupConfig] = Field(default_factory=list, max_length=1000)

    @field_validator("timezone")
    @classmethod
    def _known_zone(cls, value: str) -> str:
        try:
            ZoneInfo(value)
        except (ZoneInfoNotFoundError, ValueError) as exc:
            raise ValueError(f"unknown IANA time zone {value!r}") from exc
        return value

    @field_validator("p_max_kw")
    @classmethod
    def _limits_ordered(cls, value: float, info: ValidationInfo) -> float:
        p_min = info.data.get("p_min_kw")
        if p_min is not None and p_min >= value:
            raise ValueError(f"p_min_kw ({p_min:g}) must be < p_max_kw ({value:g})")
        return value

    @field_validator("ewh_groups", "pv_groups")
    @classmethod
    def _unique_ids(
        cls, value: list[EwhGroupConfig | PvGroupConfig], info: ValidationInfo
    ) -> list[EwhGroupConfig | PvGroupConfig]:
        """Group ids are unique across EWH and PV groups (the PV groups are checked against both)."""
        ewh: list[EwhGroupConfig] = (
            [] if info.field_name == "ewh_groups" else info.data.get("ewh_groups") or []
        )
        seen = {g.group_id: f"ewh_groups/{i}" for i, g in enumerate(ewh)}
        for i, g in enumerate(value):
            where = f"{info.field_name}/{i}"
            if g.group_id in seen:
                raise ValueError(
                    f"group id {g.group_id!r} of {where} repeats {seen[g.group_id]}: group ids must be "
                    "unique across EWH and PV groups"
                )
            seen[g.group_id] = where
        return value


class FeederCreate(FeederConfig):
    feeder_id: Identifier


class FeederUpdate(FeederConfig):
    """Full replacement of a feeder's configuration (PUT)."""


class FeederPublic(FeederConfig):
    feeder_id: Identifier
    config_version: int = Field(ge=1, description="Incremented by every update.")
    created_at: AwareDatetime
    updated_at: AwareDatetime


class Page(ApiModel):
    total: int = Field(ge=0)
    limit: int = Field(ge=1)
    offset: int = Field(ge=0)
    next_offset: int | None = None


class FeederPage(Page):
    items: list[FeederPublic]


# ---------------------------------------------------------------------------------------------- prices
class PricesPut(ApiModel):
    """The day's hourly spot prices (24 values, local standard-time hours 0..23)."""

    resolution: Literal["PT1H"] = "PT1H"
    price_eur_per_mwh: list[PriceEurPerMwh] = Field(min_length=24, max_length=24)


class PricesPublic(PricesPut):
    feeder_id: Identifier
    date: dt.date
    updated_at: AwareDatetime


# ---------------------------------------------------------------------------------------------- control
class IntervalPeriod(ApiModel):
    """OpenADR 3 style interval: start (RFC 3339) and duration (ISO 8601)."""

    start: AwareDatetime
    duration: str = Field(pattern=r"^PT(\d+H)?(\d+M)?$", examples=["PT10M"])


class EwhState(ApiModel):
    group_id: Identifier
    soc_kwh: NonNegKwh = Field(description="Measured summed SoC at the start of the hour [kWh].")


class PvForecast(ApiModel):
    group_id: Identifier
    p_kw: HorizonKw = Field(description="Available PV power per 10-minute step to midnight [kW].")


class DrawForecast(ApiModel):
    group_id: Identifier
    draw_kwh: HorizonKwh = Field(description="Hot-water draw per 10-minute step to midnight [kWh].")


class ControlRequestCreate(ApiModel):
    """The hourly control request: measurements at the start of the hour and forecasts to midnight."""

    interval_start: FullHour = Field(
        description=f"Start of the hour to be commanded (a full hour with offset), {TIME_RANGE_TEXT}."
    )
    resolution: Literal["PT10M"] = "PT10M"
    p_transformer_measured_kw: Kw = Field(description="Mean transformer power over the last hour [kW].")
    ewh_states: list[EwhState] = Field(max_length=1000)
    pv_forecasts: list[PvForecast] = Field(default_factory=list, max_length=1000)
    p_load_forecast_kw: HorizonKw = Field(description="Passive-load forecast per step to midnight [kW].")
    ewh_draw_forecasts: list[DrawForecast] | None = Field(
        default=None, max_length=1000, description="Default: the feeder's configured draw profiles."
    )
    deadline_s: PosSeconds | None = Field(
        default=None, description="Answer deadline [s]; default the service's."
    )
    objective: Literal["dr", "no_dr"] = Field(
        default="dr",
        description="dr: eq. (1)-(7); no_dr: baseline heating at the cheapest prices, ignoring PV and the "
        "transformer limits (no shedding).",
    )


class EwhCommand(ApiModel):
    group_id: Identifier
    on: list[bool] = Field(description="On/off per 10-minute step of the commanded hour.")


class PvCommand(ApiModel):
    group_id: Identifier
    control: PvControlKind
    setpoint_kw: list[float | None] = Field(
        description="Maximum output per step [kW]; null = not curtailed, 0 for a group switched off."
    )
    off: list[bool] = Field(description="Group switched off whole in the step (on_off groups).")


class CommandSet(ApiModel):
    interval_period: IntervalPeriod
    resolution: Literal["PT10M"] = "PT10M"
    ewh: list[EwhCommand]
    pv: list[PvCommand]


class EwhPlan(ApiModel):
    group_id: Identifier
    on_before: bool = Field(description="State during the step before the horizon (from the stored plan).")
    on: list[bool]
    soc_kwh: list[float] = Field(description="Planned SoC at the start of each step and at midnight [kWh].")


class PvPlan(ApiModel):
    group_id: Identifier
    control: PvControlKind
    shed_kw: list[float]
    setpoint_kw: list[float | None]


class PlanPublic(ApiModel):
    """The whole plan to midnight produced by one control request."""

    feeder_id: Identifier
    control_request_id: str
    interval_period: IntervalPeriod
    resolution: Literal["PT10M"] = "PT10M"
    start_step: int = Field(ge=0, lt=STEPS_PER_DAY)
    n_steps: int = Field(ge=1, le=STEPS_PER_DAY)
    ewh: list[EwhPlan]
    pv: list[PvPlan]
    p_transformer_kw: list[float]


class Violation(ApiModel):
    limit: str
    group_id: str | None = None
    max_violation: float
    total: float
    steps: list[int]


#: Where the answer's schedule came from: the solver's optimum, its incumbent at the time limit, the
#: previous plan's remainder or the safe rule.
DecisionSource = Literal["optimal", "incumbent", "previous_plan", "safe_rule"]
#: How the solver part of an answer ended: a solve status, ``timeout``, ``error`` or ``not_run``.
DiagnosticsStatus = Literal["optimal", "feasible", "no_solution", "infeasible", "error", "timeout", "not_run"]


class Diagnostics(ApiModel):
    """How the answer was produced."""

    status: DiagnosticsStatus
    decision_source: DecisionSource = Field(
        description="optimal / incumbent (solver at its time limit) / previous_plan / safe_rule."
    )
    fallback_used: bool
    termination: str
    route: str
    mip_gap: float | None = None
    objective_eur: float | None = None
    spot_cost_eur: float | None = None
    shed_cost_eur: float | None = None
    switching_cost_eur: float | None = None
    slack_penalty_eur: float | None = None
    solve_time_s: float = Field(ge=0.0)
    solver_time_limit_s: float = Field(ge=0.0)
    deadline_s: float = Field(gt=0.0)
    violations: list[Violation] = Field(default_factory=list)
    warnings: list[str] = Field(default_factory=list)


class ControlResponse(ApiModel):
    control_request_id: str
    feeder_id: Identifier
    interval_start: AwareDatetime
    created_at: AwareDatetime
    commands: CommandSet
    plan: PlanPublic
    diagnostics: Diagnostics


# ---------------------------------------------------------------------------------------------- audit log
class CommandRecord(ApiModel):
    """One command issued for one group and one 10-minute step."""

    command_id: int
    feeder_id: Identifier
    control_request_id: str
    issued_at: AwareDatetime
    interval_period: IntervalPeriod
    group_kind: GroupKind
    group_id: Identifier
    ewh_on: bool | None = None
    pv_setpoint_kw: float | None = None
    pv_off: bool | None = None
    decision_source: DecisionSource


class CommandPage(Page):
    items: list[CommandRecord]


class Health(ApiModel):
    """Liveness: ``error`` (503) when the solver pool has been down for longer than the service can mend."""

    status: Literal["ok", "error"] = "ok"


class Readiness(ApiModel):
    """Readiness: ``solver_pool`` is ``ok`` when the pool can take work now."""

    status: Literal["ready", "not_ready"]
    database: Literal["ok", "error"]
    solver_pool: Literal["ok", "error"]
    database_detail: str | None = None  # why the database is not ok
    solver_pool_restarts: int = Field(
        default=0, ge=0, description="Solver pools replaced because a worker died, since the start."
    )


# ---------------------------------------------------------------------------------------------- API keys
#: Scopes of an API key, ordered: each includes the ones before it.
Scope = Literal["read", "write", "admin"]
#: A feeder id a key is bound to, or ``*`` (every feeder).
KeyFeeder = Annotated[str, Field(pattern=r"^(\*|[A-Za-z0-9][A-Za-z0-9_.-]{0,63})$", examples=["feeder-1"])]


class ApiKeyCreate(ApiModel):
    """A new API key: its scope, the feeders it is bound to, a label and an optional expiry."""

    scope: Scope
    feeders: list[KeyFeeder] = Field(min_length=1, max_length=1000)
    name: str = Field(default="", max_length=200)
    expires_at: Timestamp | None = Field(
        default=None,
        description=f"When the key stops working (in the future, {TIME_RANGE_TEXT}); none: never.",
    )


class ApiKeyPublic(ApiModel):
    """A stored API key as the API shows it: never its token or the token's digest."""

    key_id: str
    scope: Scope
    feeders: list[KeyFeeder]
    name: str
    created_at: AwareDatetime
    expires_at: AwareDatetime | None = None
    revoked: bool
    revoked_at: AwareDatetime | None = None


class ApiKeyCreated(ApiKeyPublic):
    """A key just created, with its bearer token: shown this once, never stored."""

    token: str


class ApiKeyPage(Page):
    items: list[ApiKeyPublic]
