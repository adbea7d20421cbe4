"""Pydantic request/response models of the controller service (shared by the server and the typed client).

Conventions: RFC 3339 timestamps with offsets (``AwareDatetime``), ISO 8601 durations (``PT10M``), units in
field names, no NaN or infinite numbers anywhere, unknown fields rejected. Model families follow
``<Resource>Create`` (request), ``<Resource>Public`` (response). This module must not import server code.
"""

from __future__ import annotations

import datetime as dt
import math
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
from pydantic.json_schema import JsonDict, JsonValue

#: Controller step [min] (the paper's 10 minutes), steps per day and per hour.
STEP_MIN = 10
STEPS_PER_DAY = 144
STEPS_PER_HOUR = 6

Identifier = Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$", examples=["feeder-1"])]
#: The id of an EWH group, of a PV group, of either (an :data:`Identifier`, unique across a feeder's groups).
EwhGroupId = Annotated[Identifier, Field(examples=["ewh-1"])]
PvGroupId = Annotated[Identifier, Field(examples=["pv-1"])]
GroupId = Annotated[Identifier, Field(examples=["ewh-1", "pv-1"])]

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


# ---------------------------------------------------------------------------------------------- examples
# One consistent day of feeder-1 (Europe/Zurich, standard time UTC+01:00): the OpenAPI examples, each of
# which the service accepts in this order (register, prices, the 08:00 request).
EXAMPLE_DAY = "2026-06-01"
#: Length rule of a series to midnight: ``steps_per_day - steps_per_hour * h`` values at hour ``h`` (the
#: local standard-time hour of ``interval_start``), as an OpenAPI extension for clients.
HORIZON_LENGTH_RULE: JsonDict = {
    "steps_per_day": STEPS_PER_DAY,
    "steps_per_hour": STEPS_PER_HOUR,
    "hour_of": "interval_start",
}
HORIZON_TEXT = (
    f"exactly {STEPS_PER_DAY} - {STEPS_PER_HOUR}h values, one per 10-minute step from interval_start to "
    "the feeder's local standard-time midnight, h being the local standard-time hour of interval_start "
    "(144 at 00:00, 96 at 08:00, 6 at 23:00); any other length is 422"
)


def _day_shape(steps: range, first: int, last: int) -> list[float]:
    """A half sine over the steps ``first`` .. ``last`` of the day, 0 outside [-]."""
    return [
        max(0.0, math.sin(math.pi * (k - first) / (last - first))) if first <= k <= last else 0.0
        for k in steps
    ]


def _draw_profile_kwh(scale: float) -> list[JsonValue]:
    """Hot-water draw of a group per step [kWh]: morning (06:00-09:00) and evening (18:00-21:00) peaks."""
    return [round(scale * (0.4 if 36 <= k < 54 else 0.3 if 108 <= k < 126 else 0.05), 3) for k in range(144)]


EXAMPLE_FEEDER_CONFIG: JsonDict = {
    "name": "Dorfstrasse substation, LV feeder 1",
    "timezone": "Europe/Zurich",
    "p_min_kw": -75.0,
    "p_max_kw": 250.0,
    "c_shed_eur_per_kwh": 0.342,
    "c_sw_eur": 0.01,
    "ewh_groups": [
        {
            "group_id": "ewh-1",
            "members": [3, 7, 12],
            "p_rated_kw": 13.5,
            "soc_max_kwh": 30.0,
            "draw_profile_kwh": _draw_profile_kwh(1.0),
        },
        {
            "group_id": "ewh-2",
            "members": [4, 9, 15],
            "p_rated_kw": 9.0,
            "soc_max_kwh": 20.0,
            "draw_profile_kwh": _draw_profile_kwh(0.7),
            "soc_terminal_min_kwh": 4.0,
        },
    ],
    "pv_groups": [
        {"group_id": "pv-1", "members": [3, 4, 7, 9], "p_rated_kw": 40.0, "control": "ramp"},
        {"group_id": "pv-2", "members": [12, 15], "p_rated_kw": 25.0, "control": "on_off"},
    ],
}
EXAMPLE_FEEDER: JsonDict = {"feeder_id": "feeder-1", **EXAMPLE_FEEDER_CONFIG}
EXAMPLE_PRICES: JsonDict = {
    "resolution": "PT1H",
    "price_eur_per_mwh": [
        78.2, 72.5, 69.8, 68.1, 70.4, 79.9, 96.3, 112.7, 98.4, 71.2, 42.5, 18.3,
        6.9, 4.1, 12.6, 35.8, 68.9, 104.2, 131.5, 142.8, 121.4, 101.7, 92.3, 84.6,
    ],
}  # fmt: skip
_STEPS_FROM_8 = range(8 * STEPS_PER_HOUR, STEPS_PER_DAY)
EXAMPLE_CONTROL_REQUEST: JsonDict = {
    "interval_start": f"{EXAMPLE_DAY}T08:00:00+01:00",
    "resolution": "PT10M",
    "p_transformer_measured_kw": 18.4,
    "ewh_states": [{"group_id": "ewh-1", "soc_kwh": 17.5}, {"group_id": "ewh-2", "soc_kwh": 11.2}],
    "pv_forecasts": [
        {"group_id": g, "p_kw": [round(0.9 * p_kw * x, 2) for x in _day_shape(_STEPS_FROM_8, 36, 120)]}
        for g, p_kw in (("pv-1", 40.0), ("pv-2", 25.0))
    ],
    "p_load_forecast_kw": [round(12.0 + 6.0 * x, 2) for x in _day_shape(_STEPS_FROM_8, 96, 138)],
    "deadline_s": 10.0,
    "objective": "dr",
}

_OFF6: list[JsonValue] = [False] * 6
_NULL6: list[JsonValue] = [None] * 6
_HOUR_23: JsonDict = {"start": f"{EXAMPLE_DAY}T23:00:00+01:00", "duration": "PT1H"}
#: The answer to the 23:00 request of the example day (ewh-2 below its terminal SoC heats in the last
#: two steps; no PV at night).
EXAMPLE_PLAN: JsonDict = {
    "feeder_id": "feeder-1",
    "control_request_id": "46f7d150be1849e19e55b416da0b8dd3",
    "interval_period": _HOUR_23,
    "resolution": "PT10M",
    "start_step": 138,
    "n_steps": 6,
    "ewh": [
        {
            "group_id": "ewh-1",
            "on_before": False,
            "on": _OFF6,
            "soc_kwh": [21.3, 21.25, 21.2, 21.15, 21.1, 21.05, 21.0],
        },
        {
            "group_id": "ewh-2",
            "on_before": False,
            "on": [False, False, False, False, True, True],
            "soc_kwh": [2.1, 2.065, 2.03, 1.995, 1.96, 3.425, 4.89],
        },
    ],
    "pv": [
        {"group_id": "pv-1", "control": "ramp", "shed_kw": [0.0] * 6, "setpoint_kw": _NULL6},
        {"group_id": "pv-2", "control": "on_off", "shed_kw": [0.0] * 6, "setpoint_kw": _NULL6},
    ],
    "p_transformer_kw": [12.0, 12.0, 12.0, 12.0, 21.0, 21.0],
    "grid_limits": [],
    "pv_shed_mode": "planned",
}
EXAMPLE_CONTROL_RESPONSE: JsonDict = {
    "control_request_id": EXAMPLE_PLAN["control_request_id"],
    "feeder_id": "feeder-1",
    "interval_start": _HOUR_23["start"],
    "created_at": f"{EXAMPLE_DAY}T22:00:00.437Z",
    "commands": {
        "interval_period": _HOUR_23,
        "resolution": "PT10M",
        "ewh": [
            {"group_id": "ewh-1", "on": _OFF6},
            {"group_id": "ewh-2", "on": [False, False, False, False, True, True]},
        ],
        "pv": [
            {"group_id": "pv-1", "control": "ramp", "setpoint_kw": _NULL6, "off": _OFF6},
            {"group_id": "pv-2", "control": "on_off", "setpoint_kw": _NULL6, "off": _OFF6},
        ],
    },
    "plan": EXAMPLE_PLAN,
    "diagnostics": {
        "status": "optimal",
        "decision_source": "optimal",
        "fallback_used": False,
        "termination": "dp: transformer limits not binding",
        "route": "fast",
        "mip_gap": 0.0,
        "objective_eur": 0.2638,
        "spot_cost_eur": 0.2538,
        "shed_cost_eur": 0.0,
        "switching_cost_eur": 0.01,
        "slack_penalty_eur": 0.0,
        "solve_time_s": 0.436,
        "solver_time_limit_s": 6.133,
        "deadline_s": 10.0,
        "violations": [],
        "warnings": [],
    },
}
_STORED_AT = f"{EXAMPLE_DAY}T04:12:09Z"
EXAMPLE_FEEDER_PUBLIC: JsonDict = {
    **EXAMPLE_FEEDER,
    "config_version": 1,
    "created_at": _STORED_AT,
    "updated_at": _STORED_AT,
}
EXAMPLE_COMMAND_RECORD: JsonDict = {
    "command_id": 1297,
    "feeder_id": "feeder-1",
    "control_request_id": EXAMPLE_PLAN["control_request_id"],
    "issued_at": EXAMPLE_CONTROL_RESPONSE["created_at"],
    "interval_period": {"start": f"{EXAMPLE_DAY}T23:40:00+01:00", "duration": "PT10M"},
    "group_kind": "ewh",
    "group_id": "ewh-2",
    "ewh_on": True,
    "pv_setpoint_kw": None,
    "pv_off": None,
    "decision_source": "optimal",
}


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
#: Largest bus id of a registered network [-].
BUS_ID_MAX = 10**6
#: Largest series resistance or reactance of one line or of the transformer [ohm].
Z_MAX_OHM = 100.0
BusId = Annotated[int, Field(strict=True, ge=0, le=BUS_ID_MAX, examples=[3])]
Ohm = Annotated[float, Field(strict=True, ge=0.0, le=Z_MAX_OHM)]
#: How the controller holds eq. (1): the paper's transformer limits, one pair of limits per outgoing
#: feeder at its head, or linear voltage-rise limits at every bus of the registered network.
ControllerMode = Literal["transformer", "feeder_heads", "voltage"]


class GroupAtBus(ApiModel):
    """Where the members of a group sit: the share of its rated power at one bus."""

    bus_id: BusId
    share: float = Field(
        strict=True, gt=0.0, le=1.0, description="Share of the group's rated power at this bus [-]."
    )


class BusConfig(ApiModel):
    """One bus of the registered network."""

    bus_id: BusId
    load_share: float = Field(
        default=0.0,
        strict=True,
        ge=0.0,
        le=1.0,
        description="Share of the feeder's passive load (`p_load_forecast_kw`) at this bus [-]. All zero: "
        "the load is spread evenly over every bus but the slack; otherwise the shares sum to 1.",
    )


class LineConfig(ApiModel):
    """One line (cable or overhead line) of the registered network: its whole series impedance."""

    from_bus: BusId
    to_bus: BusId
    r_ohm: Ohm = Field(description="Series resistance [ohm].")
    x_ohm: Ohm = Field(description="Series reactance [ohm]; r_ohm and x_ohm are not both 0.")


class NetworkConfig(ApiModel):
    """A radial LV network: buses, lines, the slack bus (the substation's LV busbar)."""

    slack_bus: BusId
    v_nom_v: float = Field(
        default=400.0, strict=True, gt=0.0, le=1e5, description="Nominal line-to-line voltage [V]."
    )
    v_source_pu: float = Field(
        default=1.0,
        strict=True,
        ge=0.8,
        le=1.2,
        description="Voltage of the slack bus (LV busbar) the rises are counted from [p.u.]; sets the "
        "linearisation of mode `voltage`.",
    )
    transformer_r_ohm: Ohm = Field(default=0.0, description="Transformer resistance referred to LV [ohm].")
    transformer_x_ohm: Ohm = Field(default=0.0, description="Transformer reactance referred to LV [ohm].")
    buses: list[BusConfig] = Field(min_length=2, max_length=5000, description="Every bus, the slack too.")
    lines: list[LineConfig] = Field(
        min_length=1, max_length=5000, description="Every line; together a tree that reaches every bus."
    )


class FeederHeadConfig(ApiModel):
    """The limits of eq. (1) at the head of one outgoing feeder (the line from the slack bus)."""

    head_bus: BusId = Field(
        description="The first bus of the outgoing feeder (the far end of its head line)."
    )
    p_min_kw: Kw = Field(description="Backflow limit at the feeder head, usually negative [kW].")
    p_max_kw: Kw = Field(description="Peak limit at the feeder head [kW]; must be > p_min_kw.")


class EwhGroupConfig(ApiModel):
    """One controllable EWH group (one on/off signal for all members, paper III.B)."""

    group_id: EwhGroupId
    members: list[MemberIndex] = Field(default_factory=list, max_length=10_000)
    buses: list[GroupAtBus] = Field(
        default_factory=list,
        max_length=10_000,
        description="Where the members sit (shares summing to 1); required in the feeder-aware modes.",
    )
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

    group_id: PvGroupId
    members: list[MemberIndex] = Field(default_factory=list, max_length=10_000)
    buses: list[GroupAtBus] = Field(
        default_factory=list,
        max_length=10_000,
        description="Where the members sit (shares summing to 1); required in the feeder-aware modes.",
    )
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
    p_min_kw: Kw = Field(
        description="Transformer backflow limit of eq. (1), usually negative [kW]; must be < p_max_kw (422 "
        "at #/p_max_kw otherwise).",
        json_schema_extra={"x-rule": "p_min_kw < p_max_kw"},
    )
    p_max_kw: Kw = Field(
        description="Transformer peak limit of eq. (1) [kW]; must be > p_min_kw (422 at #/p_max_kw "
        "otherwise).",
        json_schema_extra={"x-rule": "p_min_kw < p_max_kw"},
    )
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
    ewh_groups: list[EwhGroupConfig] = Field(
        min_length=1,
        max_length=1000,
        description="The EWH groups (at least one); group ids are unique across EWH and PV groups.",
        json_schema_extra={"x-rule": "group_id unique across ewh_groups and pv_groups"},
    )
    pv_groups: list[PvGroupConfig] = Field(
        default_factory=list,
        max_length=1000,
        description="The PV groups; group ids are unique across EWH and PV groups.",
        json_schema_extra={"x-rule": "group_id unique across ewh_groups and pv_groups"},
    )
    controller_mode: ControllerMode = Field(
        default="transformer",
        description="`transformer`: eq. (1) at the transformer (p_min_kw, p_max_kw), the paper's controller. "
        "`feeder_heads`: eq. (1) at the transformer and at each outgoing feeder's head (`feeder_heads`). "
        "`voltage`: eq. (1) at the transformer and linear voltage-rise limits at every bus of `network`. "
        "The feeder-aware modes need `network` and every group's `buses`.",
    )
    network: NetworkConfig | None = Field(default=None, description="The feeder's radial LV network.")
    feeder_heads: list[FeederHeadConfig] = Field(
        default_factory=list,
        max_length=100,
        description="Limits per outgoing feeder, one entry for each in mode `feeder_heads`.",
    )
    v_rise_limit_pu: float = Field(
        default=0.03, strict=True, gt=0.0, le=0.2, description="Voltage-rise limit of mode `voltage` [p.u.]."
    )
    pv_spike_margin_kw_per_kwp: float = Field(
        default=0.0,
        strict=True,
        ge=0.0,
        le=1.0,
        description="PV spike margin [kW/kWp]: for a PV forecast sent without p_peak_kw, the peak of each "
        "step with PV is min(p_rated_kw, p_kw + margin x p_rated_kw) (p_kw where p_kw is 0 or above "
        "p_rated_kw), and eq. (1)'s backflow side and the grid limits are planned against it. 0: the mean "
        "(p_kw) everywhere.",
    )
    v_margin_pu: float = Field(
        default=1e-4,
        strict=True,
        ge=0.0,
        le=0.1,
        description="Planning margin below v_rise_limit_pu in mode `voltage` [p.u.]; must be < "
        "v_rise_limit_pu.",
    )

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
    """A feeder to register: its id and configuration."""

    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE_FEEDER]})

    feeder_id: Identifier


class FeederUpdate(FeederConfig):
    """Full replacement of a feeder's configuration (PUT)."""

    model_config = ConfigDict(json_schema_extra={"examples": [{**EXAMPLE_FEEDER_CONFIG, "c_sw_eur": 0.02}]})


class FeederPublic(FeederConfig):
    """A registered feeder: its id, configuration and version."""

    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE_FEEDER_PUBLIC]})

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
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"items": [EXAMPLE_FEEDER_PUBLIC], "total": 1, "limit": 100, "offset": 0, "next_offset": None}
            ]
        }
    )

    items: list[FeederPublic]


# ---------------------------------------------------------------------------------------------- prices
class PricesPut(ApiModel):
    """The day's hourly spot prices (24 values, local standard-time hours 0..23)."""

    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE_PRICES]})

    resolution: Literal["PT1H"] = "PT1H"
    price_eur_per_mwh: list[PriceEurPerMwh] = Field(
        min_length=24,
        max_length=24,
        description="Spot price of each hour 0..23 of the feeder's local standard-time day [EUR/MWh].",
    )


class PricesPublic(PricesPut):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {**EXAMPLE_PRICES, "feeder_id": "feeder-1", "date": EXAMPLE_DAY, "updated_at": _STORED_AT}
            ]
        }
    )

    feeder_id: Identifier
    date: dt.date
    updated_at: AwareDatetime


# ---------------------------------------------------------------------------------------------- control
class IntervalPeriod(ApiModel):
    """OpenADR 3 style interval: start (RFC 3339) and duration (ISO 8601)."""

    start: AwareDatetime
    duration: str = Field(pattern=r"^PT(\d+H)?(\d+M)?$", examples=["PT10M"])


class EwhState(ApiModel):
    group_id: EwhGroupId
    soc_kwh: NonNegKwh = Field(
        description="Measured summed SoC at the start of the hour [kWh]; at most the group's soc_max_kwh "
        "(422 otherwise).",
        json_schema_extra={"x-rule": "soc_kwh <= soc_max_kwh of the group"},
    )


class PvForecast(ApiModel):
    group_id: PvGroupId
    p_kw: HorizonKw = Field(
        description=f"Available PV power per 10-minute step, the step's mean [kW]: {HORIZON_TEXT}.",
        json_schema_extra={"x-length": HORIZON_LENGTH_RULE},
    )
    p_peak_kw: HorizonKw | None = Field(
        default=None,
        description="Largest available PV power within each 10-minute step (e.g. its largest minute) [kW], "
        "as many values as p_kw; each at least p_kw's value of the step and at most the group's p_rated_kw "
        "(or p_kw's value where that is above it), 422 otherwise. Eq. (1)'s backflow side and the grid "
        "limits are then planned against the peak, the shed energy and its cost on p_kw. Absent: the "
        "feeder's pv_spike_margin_kw_per_kwp gives the peak (none at margin 0).",
        json_schema_extra={
            "x-length": "the length of p_kw",
            "x-rule": "p_kw[k] <= p_peak_kw[k] <= max(p_rated_kw of the group, p_kw[k])",
        },
    )
    p_scenarios_kw: list[HorizonKw] | None = Field(
        default=None,
        min_length=1,
        max_length=50,
        description="Optional scenarios of the available PV per 10-minute step [kW] (e.g. drawn from the "
        "forecast's error model), each as many values as p_kw; every PV forecast of a request gives the "
        "same number or none. Used by uncertainty modes scenario and chance.",
    )
    p_upper_kw: HorizonKw | None = Field(
        default=None,
        description="Optional upper bound of the available PV per 10-minute step [kW], as many values as "
        "p_kw, at least p_kw's value. Used by uncertainty mode robust.",
    )


#: Who sheds the PV: the controller's commands (``planned``) or the plant's real-time guard (``realtime``).
PvShedMode = Literal["planned", "realtime"]


class UncertaintyRequest(ApiModel):
    """How the controller plans with the PV forecasts' spread (the point forecast alone by default)."""

    mode: Literal["deterministic", "scenario", "chance", "robust"] = Field(
        default="deterministic",
        description="deterministic: the point forecast p_kw alone. scenario: the lowest expected cost over "
        "the PV scenarios (every PV forecast's p_scenarios_kw). chance: eq. (1) and the grid limits planned "
        "against the scenarios' `level` quantile per step (never below p_kw). robust: planned against every "
        "PV forecast's p_upper_kw. A mode without the series it needs is 422.",
    )
    level: float = Field(
        default=0.9, ge=0.5, le=1.0, description="Quantile level of mode chance [-], in [0.5, 1]."
    )
    recourse: Literal["shed", "full"] = Field(
        default="shed",
        description="Mode scenario: shed (one heater plan for the horizon, chosen among candidate plans "
        "by its expected cost with the PV shed per scenario) or full (the two-stage MILP: heaters and shed "
        "per scenario after the first shared_steps steps; exact, much slower).",
    )
    shared_steps: int = Field(
        default=6,
        ge=1,
        le=STEPS_PER_DAY,
        description="Mode scenario, recourse full: steps shared by every "
        "scenario (6: the hour the answer commands).",
    )


class DrawForecast(ApiModel):
    group_id: EwhGroupId
    draw_kwh: HorizonKwh = Field(
        description=f"Hot-water draw per 10-minute step [kWh]: {HORIZON_TEXT}.",
        json_schema_extra={"x-length": HORIZON_LENGTH_RULE},
    )


class FeederHeadMeasurement(ApiModel):
    """The power measured at the head of one outgoing feeder (the LV board's meter of that feeder)."""

    head_bus: BusId = Field(description="The first bus of the outgoing feeder, as in the feeder_heads.")
    p_kw: Kw = Field(description="Mean power flowing into the feeder over the last hour [kW].")


#: Optional request fields at the value that leaves them unused: left out of the content hash and of what
#: the client sends, so a request that does not use them is the same request to a service without them.
UNUSED_AT: dict[str, object] = {"uncertainty": None, "pv_shed_mode": "planned"}


def unused_fields(body: ControlRequestCreate) -> set[str]:
    """The fields of :data:`UNUSED_AT` that ``body`` leaves unused."""
    return {name for name, value in UNUSED_AT.items() if getattr(body, name) == value}


class ControlRequestCreate(ApiModel):
    """The hourly control request: measurements at the start of the hour and forecasts to midnight."""

    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE_CONTROL_REQUEST]})

    interval_start: FullHour = Field(
        description="Start of the hour to be commanded: RFC 3339 with offset, a full hour of the feeder's "
        "local standard time (the zone's offset without DST, e.g. 2026-06-01T08:00:00+01:00 or "
        "2026-06-01T07:00:00Z for Europe/Zurich); a full UTC hour that is not a full local standard-time "
        f"hour (+05:30 zones) is 422. Valid {TIME_RANGE_TEXT}. Its local standard-time date selects "
        "the day's prices and its hour h the length 144 - 6h of every series.",
        json_schema_extra={"x-rule": "full hour of the feeder's local standard time"},
    )
    resolution: Literal["PT10M"] = "PT10M"
    p_transformer_measured_kw: Kw = Field(description="Mean transformer power over the last hour [kW].")
    p_feeder_heads_measured_kw: list[FeederHeadMeasurement] | None = Field(
        default=None,
        max_length=100,
        description="Optional: the power measured at each outgoing feeder's head over the last hour, for "
        "the feeders of the feeder's `feeder_heads` (each at most once; another head bus is 422). Like "
        "`p_transformer_measured_kw`, part of the request's content hash and not used in the optimisation.",
    )
    ewh_states: list[EwhState] = Field(
        max_length=1000,
        description="The measured SoC of every EWH group of the feeder, each group once (a missing, "
        "unknown or repeated group is 422).",
        json_schema_extra={"x-rule": "every EWH group of the feeder exactly once"},
    )
    pv_forecasts: list[PvForecast] = Field(
        default_factory=list,
        max_length=1000,
        description="The forecast of every PV group of the feeder, each group once (a missing, unknown or "
        "repeated group is 422).",
        json_schema_extra={"x-rule": "every PV group of the feeder exactly once"},
    )
    p_load_forecast_kw: HorizonKw = Field(
        description=f"Passive-load forecast per 10-minute step [kW]: {HORIZON_TEXT}.",
        json_schema_extra={"x-length": HORIZON_LENGTH_RULE},
    )
    ewh_draw_forecasts: list[DrawForecast] | None = Field(
        default=None,
        max_length=1000,
        description="Draw forecasts of some or all EWH groups (an unknown group is 422); a group not listed "
        "draws its configured profile from the hour on.",
    )
    deadline_s: PosSeconds | None = Field(
        default=None,
        description="Answer deadline [s]; default the service's PVDR_DEADLINE_DEFAULT_S (5 s); at most its "
        "PVDR_DEADLINE_MAX_S (60 s unless configured otherwise; 422 above). Not part of the content hash.",
        json_schema_extra={"x-maximum-setting": "PVDR_DEADLINE_MAX_S"},
    )
    objective: Literal["dr", "no_dr"] = Field(
        default="dr",
        description="dr: eq. (1)-(7); no_dr: baseline heating at the cheapest prices, ignoring PV and the "
        "transformer limits (no shedding).",
    )
    uncertainty: UncertaintyRequest | None = Field(
        default=None,
        description="Optional: plan with the PV forecasts' spread (scenarios, a quantile or the upper "
        "bound). Absent: deterministic, on p_kw alone.",
    )
    pv_shed_mode: PvShedMode = Field(
        default="planned",
        description="planned: the PV commands carry the plan's shed (ramp setpoints, on_off groups off). "
        "realtime: the PV commands curtail nothing and the plan's shed_kw is only its expected recourse; "
        "the plant's real-time backflow guard sheds what the realised PV needs, heaters first. Only for a "
        "plant that runs such a guard: the service cannot see whether it does.",
    )


class EwhCommand(ApiModel):
    group_id: EwhGroupId
    on: list[bool] = Field(description="On/off per 10-minute step of the commanded hour.")


class PvCommand(ApiModel):
    group_id: PvGroupId
    control: PvControlKind
    setpoint_kw: list[float | None] = Field(
        description="Maximum output per step [kW]; null = not curtailed, 0 for a group switched off. A "
        "ramp group's limit is the PV the step was planned against (the forecast's p_peak_kw where given or "
        "derived from the feeder's spike margin, else p_kw) minus the planned shed; null throughout with "
        "pv_shed_mode realtime."
    )
    off: list[bool] = Field(description="Group switched off whole in the step (on_off groups).")


class CommandSet(ApiModel):
    interval_period: IntervalPeriod
    resolution: Literal["PT10M"] = "PT10M"
    ewh: list[EwhCommand]
    pv: list[PvCommand]


class EwhPlan(ApiModel):
    group_id: EwhGroupId
    on_before: bool = Field(description="State during the step before the horizon (from the stored plan).")
    on: list[bool]
    soc_kwh: list[float] = Field(description="Planned SoC at the start of each step and at midnight [kWh].")


class PvPlan(ApiModel):
    group_id: PvGroupId
    control: PvControlKind
    shed_kw: list[float]
    setpoint_kw: list[float | None]


class GridLimitPlan(ApiModel):
    """A grid limit of the feeder's controller mode and its planned value per step (modes `feeder_heads`:
    power into an outgoing feeder [kW]; `voltage`: linearised voltage rise at a bus [p.u.])."""

    name: str = Field(max_length=200, description="e.g. `feeder head 1` or `bus 20 voltage`.")
    lower: float | None = Field(description="Lower limit [kW or p.u.], `null` if none.")
    upper: float | None = Field(description="Upper limit [kW or p.u.], `null` if none.")
    value: list[float] = Field(description="Planned value at each step of the horizon [kW or p.u.].")


class PlanPublic(ApiModel):
    """The whole plan to midnight produced by one control request."""

    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE_PLAN]})

    feeder_id: Identifier
    control_request_id: str
    interval_period: IntervalPeriod
    resolution: Literal["PT10M"] = "PT10M"
    start_step: int = Field(ge=0, lt=STEPS_PER_DAY)
    n_steps: int = Field(ge=1, le=STEPS_PER_DAY)
    ewh: list[EwhPlan]
    pv: list[PvPlan]
    p_transformer_kw: list[float]
    grid_limits: list[GridLimitPlan] = Field(
        default_factory=list, description="The controller mode's grid limits (empty in mode `transformer`)."
    )
    pv_shed_mode: PvShedMode = Field(
        default="planned",
        description="The request's pv_shed_mode: planned (the PV commands carry shed_kw) or realtime (they "
        "curtail nothing; shed_kw is the shed the plan expects of the plant's guard).",
    )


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
    """The answer to a control request: the hour's commands, the plan to midnight, diagnostics."""

    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE_CONTROL_RESPONSE]})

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

    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE_COMMAND_RECORD]})

    command_id: int
    feeder_id: Identifier
    control_request_id: str
    issued_at: AwareDatetime
    interval_period: IntervalPeriod
    group_kind: GroupKind
    group_id: GroupId
    ewh_on: bool | None = None
    pv_setpoint_kw: float | None = None
    pv_off: bool | None = None
    decision_source: DecisionSource


class CommandPage(Page):
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "items": [EXAMPLE_COMMAND_RECORD],
                    "total": 48,
                    "limit": 1,
                    "offset": 47,
                    "next_offset": None,
                }
            ]
        }
    )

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

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "scope": "write",
                    "feeders": ["feeder-1"],
                    "name": "scada-feeder-1",
                    "expires_at": "2099-12-31T23:00:00Z",
                }
            ]
        }
    )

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
