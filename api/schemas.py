"""Pydantic request/response models of the controller service (shared by the server and the typed client).

Conventions: RFC 3339 timestamps with offsets (``AwareDatetime``), ISO 8601 durations (``PT10M``), units in
field names, no NaN or infinite numbers anywhere, unknown fields rejected. Model families follow
``<Resource>Create`` (request), ``<Resource>Public`` (response). This module must not import server code.
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Literal
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from pydantic import (
    AfterValidator,
    AwareDatetime,
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

#: Controller step [min] (the paper's 10 minutes), steps per day and per hour.
STEP_MIN = 10
STEPS_PER_DAY = 144
STEPS_PER_HOUR = 6

Identifier = Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$", examples=["feeder-1"])]
NonNegFloat = Annotated[float, Field(ge=0.0)]
PosFloat = Annotated[float, Field(gt=0.0)]
DayProfile = Annotated[list[NonNegFloat], Field(min_length=STEPS_PER_DAY, max_length=STEPS_PER_DAY)]
HorizonSeries = Annotated[list[NonNegFloat], Field(min_length=1, max_length=STEPS_PER_DAY)]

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


FullHour = Annotated[AwareDatetime, AfterValidator(_full_hour)]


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
    members: list[Annotated[int, Field(ge=0)]] = Field(default_factory=list, max_length=10_000)
    p_rated_kw: PosFloat = Field(description="Summed rated electric power of the members [kW].")
    soc_max_kwh: PosFloat = Field(description="Summed storage capacity [kWh].")
    draw_profile_kwh: DayProfile = Field(
        description="Typical hot-water draw per 10-minute step over a day (144 values) [kWh]; the default "
        "draw forecast of a control request and the source of the terminal SoC requirement."
    )
    soc_terminal_min_kwh: NonNegFloat | None = Field(
        default=None,
        description="Minimum SoC at midnight [kWh]; default the first step of the draw profile (eq. 5).",
    )


class PvGroupConfig(ApiModel):
    """One PV group: ``ramp`` (individually controlled, continuous) or ``on_off`` (switched whole)."""

    group_id: Identifier
    members: list[Annotated[int, Field(ge=0)]] = Field(default_factory=list, max_length=10_000)
    p_rated_kw: NonNegFloat = Field(description="Summed rated power of the members [kWp].")
    control: PvControlKind = "ramp"


class FeederConfig(ApiModel):
    """The controller configuration of one feeder."""

    name: str | None = Field(default=None, max_length=200)
    timezone: str = Field(
        default="Europe/Zurich",
        max_length=64,
        description="IANA time zone; the controller day is the zone's standard-time day (always 144 steps).",
    )
    p_min_kw: float = Field(description="Transformer backflow limit of eq. (1), usually negative [kW].")
    p_max_kw: float = Field(description="Transformer peak limit of eq. (1) [kW].")
    c_shed_eur_per_kwh: NonNegFloat = 0.342
    c_sw_eur: NonNegFloat = Field(default=0.0, description="Penalty per switching action of one group [EUR].")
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

    @model_validator(mode="after")
    def _consistent(self) -> FeederConfig:
        ids = [g.group_id for g in self.ewh_groups] + [g.group_id for g in self.pv_groups]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"group ids must be unique across EWH and PV groups, repeated: {dup}")
        return self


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
    price_eur_per_mwh: list[Annotated[float, Field(ge=-10_000.0, le=100_000.0)]] = Field(
        min_length=24, max_length=24
    )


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
    soc_kwh: NonNegFloat = Field(description="Measured summed SoC at the start of the hour [kWh].")


class PvForecast(ApiModel):
    group_id: Identifier
    p_kw: HorizonSeries = Field(description="Available PV power per 10-minute step to midnight [kW].")


class DrawForecast(ApiModel):
    group_id: Identifier
    draw_kwh: HorizonSeries = Field(description="Hot-water draw per 10-minute step to midnight [kWh].")


class ControlRequestCreate(ApiModel):
    """The hourly control request: measurements at the start of the hour and forecasts to midnight."""

    interval_start: FullHour = Field(
        description="Start of the hour to be commanded (a full hour, with offset)."
    )
    resolution: Literal["PT10M"] = "PT10M"
    p_transformer_measured_kw: float = Field(
        ge=-1e6, le=1e6, description="Mean transformer power over the last hour [kW]."
    )
    ewh_states: list[EwhState] = Field(max_length=1000)
    pv_forecasts: list[PvForecast] = Field(default_factory=list, max_length=1000)
    p_load_forecast_kw: HorizonSeries = Field(description="Passive-load forecast per step to midnight [kW].")
    ewh_draw_forecasts: list[DrawForecast] | None = Field(
        default=None, max_length=1000, description="Default: the feeder's configured draw profiles."
    )
    deadline_s: PosFloat | None = Field(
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
    solver_pool_restarts: int = Field(
        default=0, ge=0, description="Solver pools replaced because a worker died, since the start."
    )
