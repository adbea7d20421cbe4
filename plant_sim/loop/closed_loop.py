"""The closed loop: the plant replays the data minute by minute and asks the controller every hour.

The plant sends the controller only what a DSO's field devices would report (transformer power measured
over the last hour, forecasts to midnight, the day's prices, EWH SoC per group) through
:class:`api.client.ControllerApi` (over HTTP or in-process), and applies the commands it gets back. Every
operating mode uses the same plant; they differ only in when the plant asks and what forecast it sends:

========== ======================================== =====================================================
mode       asks the controller                      PV forecast sent
========== ======================================== =====================================================
perfect    once a day at 00:00                      the actual 10-min means (deterministic reference)
day_ahead  once a day at 00:00, never updated       the day-ahead forecast issued at 00:00
mpc        at every full hour (horizon to midnight) the forecast re-issued at that hour
no_dr      once a day at 00:00, ``objective=no_dr`` none needed (spot prices and switching penalty only)
========== ======================================== =====================================================

If the controller is unreachable or misses its deadline, the plant keeps applying the last plan it received
(as field devices would), counts the missed hour and asks again the next hour. With no plan at all for the
current day the heaters are left to their thermostats and PV to the real-time guard.
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Literal, cast, get_args

import numpy as np

from api.client import (
    ControllerApi,
    ControlRequestCreate,
    DrawForecast,
    EwhGroupConfig,
    EwhState,
    FeederCreate,
    PlanPublic,
    PvForecast,
    PvGroupConfig,
    ServerError,
    TransportError,
    UncertaintyRequest,
)
from plant_sim.devices.ewh import EwhParams, draw_kwh_1min, draw_kwh_per_step, initial_soc_kwh
from plant_sim.forecast.forecast import (
    ForecastParams,
    load_forecast,
    pv_forecast,
    pv_perfect_forecast,
    pv_perfect_peak,
)
from plant_sim.forecast.hot_water_demand import (
    DRAW_FORECASTS,
    WINDOW_DAYS,
    delivered_kwh,
    learned_daily_kwh,
)
from plant_sim.forecast.scenarios import N_SCENARIOS_DEFAULT, pv_scenarios, pv_upper_bound
from plant_sim.grid.feeder import Feeder
from plant_sim.grid.network_model import bus_feeder, rise_sensitivity_pu_per_kw
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.inputs.hot_water import seasonal_demand_factors
from plant_sim.inputs.pv_minute import spike_margin_kw_per_kwp
from plant_sim.inputs.reference_data import ReferenceYear
from plant_sim.loop.guard import GUARD_LIMITS, GuardParams
from plant_sim.loop.plant import V_RISE_LIMIT_PU, PlantConfig, PlantMinutes, run_block
from plant_sim.loop.registration import (
    CONTROLLER_MODES,
    feeder_head_limits,
    group_buses,
    network_config,
)
from plant_sim.timebase import (
    DAYS_PER_YEAR,
    HOURS_PER_YEAR,
    MINUTES_PER_DAY,
    MINUTES_PER_HOUR,
    STEP_MIN,
    STEPS_PER_DAY,
    STEPS_PER_HOUR,
    local_date,
    local_datetime,
)

MODES = ("perfect", "day_ahead", "mpc", "no_dr")
#: What PV eq. (1) and the grid rows are planned against (``Scenario.plan_pv``).
PLAN_PV = ("mean", "peak", "margin")
#: How the controller plans with the PV forecast's spread (``Scenario.uncertainty``).
UNCERTAINTY_MODES: tuple[str, ...] = get_args(UncertaintyRequest.model_fields["mode"].annotation)
#: Who sheds the PV (``Scenario.pv_shed_mode``): the controller's commands or the plant's real-time guard.
PV_SHED_MODES: tuple[str, ...] = get_args(ControlRequestCreate.model_fields["pv_shed_mode"].annotation)
ControllerModeName = Literal["transformer", "feeder_heads", "voltage"]


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run.

    Attributes
    ----------
    mode : one of :data:`MODES`.
    penetration : PV penetration, yearly PV energy / yearly consumption [-] (sets the kWp per household).
    p_min_kw, p_max_kw : transformer limits sent to the controller and used by the guard [kW].
    start_day : index of the first kept day of the year to simulate [-].
    n_days : number of days [-]; ``None`` = to the end of the data.
    n_ewh_groups, n_pv_groups : control groups (interleaved along the feeders) [-]; ``None``: one per
        heater / per PV bus (individual control; 20 each on the reference feeder).
    pv_control : ``"auto"`` (ramp when individual, on/off when grouped), ``"ramp"`` or ``"on_off"``.
    c_sw_eur : switching penalty per group action [EUR]; c_shed_eur_per_kwh : shedding penalty [EUR/kWh].
    consumption_kwh_per_household_year : denominator of the penetration [kWh] (``None``: from the data).
    capacity_factor : PV capacity factor for the kWp conversion [-] (``None``: from the data).
    seed : seed of the initial SoC and the forecast errors.
    guard : real-time backflow guard at the plant; guard_params : how it acts (heaters first, hysteresis).
    deadline_s : answer deadline asked of the controller [s] (``None``: the service's default).
    feeder_id : the id under which the plant registers its feeder.
    controller_mode : the controller's mode, one of :data:`~plant_sim.loop.registration.CONTROLLER_MODES`:
        ``transformer`` (eq. (1) at the transformer, the paper's), ``feeder_heads`` (eq. (1) at each
        outgoing feeder head too, limits ``p_min_head_kw``) or ``voltage`` (linearised voltage-rise rows at
        every bus); the feeder-aware modes register the feeder's network and each group's buses.
    p_min_head_kw : backflow limit of each outgoing feeder head in feeder order [kW] (mode
        ``feeder_heads``; each head's peak limit is ``p_max_kw``).
    plan_pv : what PV the controller plans eq. (1) and the grid rows against, one of :data:`PLAN_PV`:
        ``mean`` (the forecast's step means only), ``peak`` (each request's PV forecast carries the step's
        largest minute, ``p_peak_kw``, where the forecast has minutes: the actual ones in mode ``perfect``;
        the step-mean forecasts of ``mpc`` and ``day_ahead`` have none, so the feeder is registered with
        the spike margin instead) or ``margin`` (the feeder is registered with the spike margin
        ``pv_spike_margin_kw_per_kwp``, the service adds it at the steps with PV).
    pv_spike_margin_kw_per_kwp : the spike margin [kW/kWp]; ``None``: derived from the year's minute PV
        (:func:`~plant_sim.inputs.pv_minute.spike_margin_kw_per_kwp`, the p99 over buses and steps with PV).
        ``feeder_heads``; each head's peak limit is ``p_max_kw``; the ``feeder_heads`` guard's limits).
    guard_limit : what the real-time guard keeps within its limit, one of
        :data:`~plant_sim.loop.guard.GUARD_LIMITS`; ``None`` (default) follows ``controller_mode``
        (``transformer`` -> ``transformer``, ``feeder_heads`` -> ``feeder_heads``, ``voltage`` ->
        ``voltage``). After construction it holds the resolved name.
    draw_forecast : what the controller is told of each day's hot-water draws, one of
        :data:`~plant_sim.forecast.hot_water_demand.DRAW_FORECASTS`: ``oracle`` (the true draws) or
        ``learned`` (each heater's delivered energy of the last days, as a DSO meters it, times the daily
        profile; :func:`~plant_sim.forecast.hot_water_demand.learned_daily_kwh`). The plant always draws
        the true ones. ``None`` (default): ``learned`` in modes ``mpc`` and ``day_ahead`` (what a DSO has),
        ``oracle`` in ``perfect`` and ``no_dr`` (the references); after construction it holds the name.
    uncertainty : how the controller plans with the PV forecast's spread, one of :data:`UNCERTAINTY_MODES`
        (``controller.uncertainty``): ``deterministic`` (the point forecast), ``scenario``, ``chance`` or
        ``robust``. In modes ``mpc`` and ``day_ahead`` each request then carries ``n_scenarios`` PV
        scenarios and the upper bound of the error model around the forecast
        (:mod:`plant_sim.forecast.scenarios`); ``chance_level`` is the quantile level of ``chance``.
    pv_shed_mode : who sheds the PV, one of :data:`PV_SHED_MODES`: ``planned`` (the controller's PV
        commands carry its plan's shed, the paper's) or ``realtime`` (the commands curtail nothing; the
        real-time guard sheds what the realised PV needs, heaters first: the recourse the uncertainty-aware
        plans assume). Needs the guard. ``None`` (default): ``realtime`` when :attr:`plans_with_spread`
        and the guard is on, else ``planned``; after construction it holds the name.
    """

    mode: str = "mpc"
    penetration: float = 0.7
    p_min_kw: float = -150.0
    p_max_kw: float = 220.0
    start_day: int = 0
    n_days: int | None = None
    n_ewh_groups: int | None = None
    n_pv_groups: int | None = None
    pv_control: str = "auto"
    c_sw_eur: float = 0.0
    c_shed_eur_per_kwh: float = 0.342
    consumption_kwh_per_household_year: float | None = None
    capacity_factor: float | None = None
    seed: int = 0
    guard: bool = True
    deadline_s: float | None = None
    feeder_id: str = "reference"
    controller_mode: str = "transformer"
    p_min_head_kw: tuple[float, ...] = ()
    plan_pv: str = "mean"
    pv_spike_margin_kw_per_kwp: float | None = None
    guard_limit: str | None = None
    draw_forecast: str | None = None
    uncertainty: str = "deterministic"
    n_scenarios: int = N_SCENARIOS_DEFAULT
    chance_level: float = 0.9
    pv_shed_mode: str | None = None
    forecast: ForecastParams = field(default_factory=ForecastParams)
    ewh: EwhParams = field(default_factory=EwhParams)
    guard_params: GuardParams = field(default_factory=GuardParams)

    def __post_init__(self) -> None:
        problems = []
        if self.mode not in MODES:
            problems.append(f"mode must be one of {list(MODES)}, got {self.mode!r}")
        if not (np.isfinite(self.penetration) and self.penetration >= 0):
            problems.append(f"penetration must be >= 0, got {self.penetration!r}")
        if not self.p_min_kw < self.p_max_kw:
            problems.append(f"p_min_kw ({self.p_min_kw}) must be < p_max_kw ({self.p_max_kw})")
        if self.pv_control not in ("auto", "ramp", "on_off"):
            problems.append(f"pv_control must be auto, ramp or on_off, got {self.pv_control!r}")
        if self.n_days is not None and self.n_days < 1:
            problems.append(f"n_days must be >= 1, got {self.n_days}")
        if self.start_day < 0:
            problems.append(f"start_day must be >= 0, got {self.start_day}")
        if self.controller_mode not in CONTROLLER_MODES:
            problems.append(
                f"controller_mode must be one of {list(CONTROLLER_MODES)}, got {self.controller_mode!r}"
            )
        if self.draw_forecast is None:  # what a DSO has in the forecast modes; the truth for the references
            object.__setattr__(
                self, "draw_forecast", "learned" if self.mode in ("mpc", "day_ahead") else "oracle"
            )
        if self.draw_forecast not in DRAW_FORECASTS:
            problems.append(
                f"draw_forecast must be one of {list(DRAW_FORECASTS)}, got {self.draw_forecast!r}"
            )
        if self.uncertainty not in UNCERTAINTY_MODES:
            problems.append(f"uncertainty must be one of {list(UNCERTAINTY_MODES)}, got {self.uncertainty!r}")
        if (
            isinstance(self.n_scenarios, bool)
            or not isinstance(self.n_scenarios, int)
            or not 1 <= self.n_scenarios <= 50
        ):
            problems.append(f"n_scenarios must be an integer in [1, 50], got {self.n_scenarios!r}")
        if not (np.isfinite(self.chance_level) and 0.5 <= self.chance_level <= 1.0):
            problems.append(f"chance_level must be in [0.5, 1], got {self.chance_level!r}")
        if self.pv_shed_mode is None:  # the uncertainty-aware plans assume the shed is the realised recourse
            realtime = self.plans_with_spread and self.guard
            object.__setattr__(self, "pv_shed_mode", "realtime" if realtime else "planned")
        if self.pv_shed_mode not in PV_SHED_MODES:
            problems.append(f"pv_shed_mode must be one of {list(PV_SHED_MODES)}, got {self.pv_shed_mode!r}")
        elif self.pv_shed_mode == "realtime" and not self.guard:
            problems.append("pv_shed_mode realtime needs the guard (the plant's real-time shed)")
        if self.plan_pv not in PLAN_PV:
            problems.append(f"plan_pv must be one of {list(PLAN_PV)}, got {self.plan_pv!r}")
        margin = self.pv_spike_margin_kw_per_kwp
        if margin is not None and not (np.isfinite(margin) and 0.0 <= margin <= 1.0):
            problems.append(f"pv_spike_margin_kw_per_kwp must be in [0, 1], got {margin!r}")
        if self.controller_mode == "feeder_heads" and not self.p_min_head_kw:
            problems.append("controller_mode feeder_heads needs p_min_head_kw (one limit per feeder head)")
        if self.guard_limit is None and self.controller_mode in GUARD_LIMITS:
            object.__setattr__(self, "guard_limit", self.controller_mode)
        if self.guard_limit not in GUARD_LIMITS:
            problems.append(f"guard_limit must be one of {list(GUARD_LIMITS)}, got {self.guard_limit!r}")
        if self.guard_limit == "feeder_heads" and not self.p_min_head_kw:
            problems.append("guard_limit feeder_heads needs p_min_head_kw (one limit per feeder head)")
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def plans_with_spread(self) -> bool:
        """Whether the controller is sent the forecast's spread: an uncertainty-aware mode of ``mpc`` or
        ``day_ahead`` (the other modes know the PV or ignore it)."""
        return self.uncertainty != "deterministic" and self.mode in ("mpc", "day_ahead")


def interleave(order: np.ndarray, n_groups: int) -> tuple[np.ndarray, ...]:
    """Split units (in their order along the feeders) into ``n_groups`` interleaved groups."""
    if not 1 <= n_groups <= len(order):
        raise ValueError(f"number of groups must be in [1, {len(order)}], got {n_groups}")
    return tuple(np.asarray(order[g::n_groups], dtype=int) for g in range(n_groups))


def feeder_order(feeder: Feeder) -> np.ndarray:
    """Load-bus column indices ordered along the feeders (feeder A outwards, then feeder B, ...)."""
    return np.lexsort((feeder.path_length_km(), feeder.feeder_index()))


@dataclass(frozen=True, eq=False)
class LoopResult:
    """Minute-resolution record of a closed-loop run (T = days x 1440 minutes, n buses, G EWH groups).

    Attributes
    ----------
    minute_times : (T,) local standard time of each minute.
    price_eur_per_mwh : (T,) spot price [EUR/MWh].
    p_load_kw : (T, n) passive load per bus [kW].
    ewh_cmd : (T, n) commanded heater states [bool].
    plant : what the plant did in those T minutes (:class:`~plant_sim.loop.plant.PlantMinutes`: heater
        SoC and power, PV available, fed in and shed, transformer power, losses, voltages).
    soc_max_kwh, ewh_p_rated_kw : (n,) heater capacity [kWh] and rated power [kW] (0 where a bus has none).
    group_soc_kwh : (T+1, G) SoC per EWH group [kWh].
    missed_hours, fallback_hours, control_hours : counts [-]; solve_seconds, http_seconds,
    powerflow_seconds, wall_seconds : timings [s].
    bus_feeder : (n,) outgoing feeder of each load bus (:func:`plant_sim.grid.network_model.bus_feeder`).
    ewh_cmd_before, ewh_applied_before : (n,) commanded and applied (command or guard) heater states in the
        minute before the record, when the record continues a run (:meth:`ClosedLoop.run_chunks`), else
        ``None`` [bool].
    """

    scenario: Scenario
    kwp_per_household: float
    utc_offset_min: int
    ewh_groups: tuple[np.ndarray, ...]
    minute_times: np.ndarray
    price_eur_per_mwh: np.ndarray
    p_load_kw: np.ndarray
    ewh_cmd: np.ndarray
    plant: PlantMinutes
    group_soc_kwh: np.ndarray
    soc_max_kwh: np.ndarray
    ewh_p_rated_kw: np.ndarray
    control_hours: int
    missed_hours: int
    fallback_hours: int
    solve_seconds: float
    http_seconds: float
    powerflow_seconds: float
    wall_seconds: float
    decision_sources: dict[str, int]
    bus_feeder: np.ndarray | None = None
    ewh_cmd_before: np.ndarray | None = None
    ewh_applied_before: np.ndarray | None = None


#: Days per record when a long run is summarised as it goes (:meth:`ClosedLoop.run_chunks`): a year of a
#: 127-bus feeder held whole takes about 4 GB, 14 days of it about 0.2 GB.
CHUNK_DAYS = 14


@dataclass
class _LoopState:
    """What a closed-loop run carries from one chunk of days to the next."""

    soc: np.ndarray
    held: np.ndarray
    total_hours: int
    plan: PlanPublic | None = None
    plan_day: int | None = None
    p_tr_last_kw: float = 0.0
    cmd_last: np.ndarray | None = None
    applied_last: np.ndarray | None = None
    delivered_history: list[np.ndarray] = field(default_factory=list)


def _guard_limit_config(feeder: Feeder, sc: Scenario) -> dict:
    """The :class:`PlantConfig` fields of ``sc.guard_limit``: the feeder heads' limits and each load bus's
    feeder, or the LinDistFlow rise sensitivities of the load buses."""
    if sc.guard_limit == "feeder_heads":
        return {
            "guard_limit": "feeder_heads",
            "p_min_head_kw": sc.p_min_head_kw,
            "bus_feeder": bus_feeder(feeder),
        }
    if sc.guard_limit == "voltage":
        return {
            "guard_limit": "voltage",
            "v_sens_pu_per_kw": rise_sensitivity_pu_per_kw(feeder, V_RISE_LIMIT_PU),
        }
    return {}


class ClosedLoop:
    """Drives one controller through ``client`` (any :class:`api.client.ControllerApi`) with the plant of
    ``feeder`` and ``year``."""

    def __init__(self, year: ReferenceYear, feeder: Feeder, scenario: Scenario, client: ControllerApi):
        if year.p_load_kw.shape[1] != feeder.n_load_bus:
            raise ValueError(f"the data has {year.p_load_kw.shape[1]} buses, the feeder {feeder.n_load_bus}")
        self.year, self.feeder, self.sc, self.client = year, feeder, scenario, client
        n = feeder.n_load_bus
        sc = scenario
        self.cf = sc.capacity_factor if sc.capacity_factor is not None else float(year.pv_p_kw_per_kwp.mean())
        cons = sc.consumption_kwh_per_household_year
        if cons is None:
            passive_kwh_year = float(year.p_load_kw.sum()) / MINUTES_PER_HOUR * (DAYS_PER_YEAR / year.n_days)
            passive = passive_kwh_year / feeder.households.sum()
            cons = passive + sc.ewh.demand_kwh_per_household_day * DAYS_PER_YEAR
        self.consumption_kwh_per_household_year = cons
        self.kwp_per_household = sc.penetration * cons / (HOURS_PER_YEAR * self.cf)
        households = feeder.households.astype(float)
        kwp_bus = feeder.pv_kwp_per_bus(self.kwp_per_household)
        self.demand_kwh_day = households * sc.ewh.demand_kwh_per_household_day * feeder.has_ewh
        cap = self.demand_kwh_day * (sc.ewh.storage_h / 24.0)
        order = feeder_order(feeder)
        ewh_order = order[feeder.has_ewh[order]]
        pv_order = order[(feeder.pv_share > 0)[order]]
        self.ewh_groups = interleave(ewh_order, sc.n_ewh_groups or max(len(ewh_order), 1))
        self.pv_groups = interleave(pv_order, sc.n_pv_groups or max(len(pv_order), 1))
        self.pv_on_off = [
            sc.pv_control == "on_off" or (sc.pv_control == "auto" and len(m) > 1) for m in self.pv_groups
        ]
        self.config = PlantConfig(
            kwp_per_bus=kwp_bus,
            ewh_capacity_kwh=cap,
            ewh_p_rated_kw=np.full(n, sc.ewh.p_rated_kw) * feeder.has_ewh,
            ewh_groups=self.ewh_groups,
            pv_groups=self.pv_groups,
            p_min_kw=sc.p_min_kw,
            guard=sc.guard,
            guard_params=sc.guard_params,
            bus_distance_km=feeder.path_length_km(),
            ewh_soc_min_kwh=cap * sc.ewh.comfort_floor_frac if sc.ewh.comfort_floor_frac > 0 else None,
            **_guard_limit_config(feeder, sc),
        )
        self.engine = PowerFlowEngine(feeder)
        self.soc0 = initial_soc_kwh(cap, sc.seed, sc.ewh.soc_init_low_frac, sc.ewh.soc_init_high_frac)
        # the mean day's draws; each day's are these times its season factor (1 with a flat demand)
        self.draw_day_kwh = draw_kwh_1min(year.hot_water_profile, self.demand_kwh_day)  # (1440, n)
        self.draw_step_kwh = draw_kwh_per_step(year.hot_water_profile, self.demand_kwh_day, STEP_MIN)
        self.draw_factor: np.ndarray | None = (
            seasonal_demand_factors(year.day_start) if sc.ewh.hot_water_season == "seasonal" else None
        )
        self._plan_cache: tuple | None = None
        # the spike margin registered with the feeder (0: the controller plans on the step means)
        self.peak_from_minutes = sc.plan_pv == "peak" and sc.mode in ("perfect", "no_dr")
        self.pv_spike_margin_kw_per_kwp = 0.0
        if sc.plan_pv == "margin" or (sc.plan_pv == "peak" and not self.peak_from_minutes):
            self.pv_spike_margin_kw_per_kwp = (
                sc.pv_spike_margin_kw_per_kwp
                if sc.pv_spike_margin_kw_per_kwp is not None
                else spike_margin_kw_per_kwp(cast(np.ndarray, year.pv_bus_p_kw_per_kwp))
            )

    # ----------------------------------------------------------------------------------------- feeder
    def feeder_config(self) -> FeederCreate:
        """The controller configuration the plant registers (what a DSO would enter)."""
        sc = self.sc
        aware = sc.controller_mode != "transformer"
        ewh = []
        for g, members in enumerate(self.ewh_groups):
            ewh.append(
                EwhGroupConfig(
                    group_id=f"ewh-{g + 1}",
                    members=[int(b) for b in members],
                    p_rated_kw=float(self.config.ewh_p_rated_kw[members].sum()),
                    soc_max_kwh=float(self.config.ewh_capacity_kwh[members].sum()),
                    draw_profile_kwh=[float(x) for x in self.draw_step_kwh[:, members].sum(axis=1)],
                    buses=group_buses(self.feeder, members, self.config.ewh_p_rated_kw) if aware else [],
                )
            )
        pv = [
            PvGroupConfig(
                group_id=f"pv-{s + 1}",
                members=[int(b) for b in members],
                p_rated_kw=float(self.config.kwp_per_bus[members].sum()),
                control="on_off" if self.pv_on_off[s] else "ramp",
                buses=group_buses(self.feeder, members, self.config.kwp_per_bus) if aware else [],
            )
            for s, members in enumerate(self.pv_groups)
        ]
        heads = []
        if sc.controller_mode == "feeder_heads":
            heads = feeder_head_limits(self.feeder, sc.p_min_head_kw, sc.p_max_kw)
        return FeederCreate(
            feeder_id=sc.feeder_id,
            name=self.feeder.name,
            p_min_kw=sc.p_min_kw,
            p_max_kw=sc.p_max_kw,
            c_shed_eur_per_kwh=sc.c_shed_eur_per_kwh,
            c_sw_eur=sc.c_sw_eur,
            ewh_groups=ewh,
            pv_groups=pv,
            controller_mode=cast(ControllerModeName, sc.controller_mode),
            network=network_config(self.feeder, self.year.p_load_kw.mean(axis=0)) if aware else None,
            feeder_heads=heads,
            pv_spike_margin_kw_per_kwp=self.pv_spike_margin_kw_per_kwp,
        )

    # ------------------------------------------------------------------------------------------- run
    def days(self) -> range:
        stop = self.year.n_days if self.sc.n_days is None else self.sc.start_day + self.sc.n_days
        if self.sc.start_day >= self.year.n_days or stop > self.year.n_days:
            raise ValueError(
                f"days {self.sc.start_day}..{stop - 1} are outside the data's {self.year.n_days} days"
            )
        return range(self.sc.start_day, stop)

    def _asks(self, hour: int) -> bool:
        return self.sc.mode == "mpc" or hour == 0

    def _request(
        self,
        d: int,
        hour: int,
        soc: np.ndarray,
        p_tr_last_kw: float,
        delivered_history: list[np.ndarray] | None = None,
    ) -> ControlRequestCreate:
        sc, year = self.sc, self.year
        sl = slice(d * MINUTES_PER_DAY, (d + 1) * MINUTES_PER_DAY)
        step = hour * STEPS_PER_HOUR
        group_kwp = np.array([self.config.kwp_per_bus[m].sum() for m in self.pv_groups])
        # each group's actual PV: its members' own minute series times their kWp, (1440, S) [kW]
        kwp_by_group = self.config.pv_group_matrix().T * self.config.kwp_per_bus[:, None]
        actual = np.asarray(cast(np.ndarray, year.pv_bus_p_kw_per_kwp)[sl]) @ kwp_by_group
        if sc.mode == "perfect":
            fc = pv_perfect_forecast(actual, step, sc.forecast)
        elif sc.mode in ("mpc", "day_ahead"):
            fc = pv_forecast(actual, step, sc.seed, d, sc.forecast, p_cap_kw=group_kwp)
        else:  # no_dr: the controller ignores PV; send the perfect curve for the record
            fc = pv_perfect_forecast(actual, step, sc.forecast)
        fc = np.asarray(fc).reshape(STEPS_PER_DAY - step, -1)
        peak = None
        if self.peak_from_minutes:  # the actual largest minute of each step (>= the step mean sent)
            peak = np.asarray(pv_perfect_peak(actual, step, sc.forecast)).reshape(fc.shape)
            peak = np.minimum(peak, np.maximum(group_kwp[None, :], fc))  # the service's bound
        spread = sc.plans_with_spread
        scen = upper = None
        if spread:  # what the forecaster knows of its errors, from the forecast alone
            scen = pv_scenarios(fc, step, sc.seed, d, sc.n_scenarios, sc.forecast, p_cap_kw=group_kwp)
            upper = pv_upper_bound(fc, step, sc.forecast, p_cap_kw=group_kwp)
        load_fc = load_forecast(year.p_load_kw[sl].sum(axis=1), step, sc.seed, d, sc.forecast)
        start = local_datetime(year.day_start[d], year.utc_offset_min) + dt.timedelta(hours=hour)
        day_draw = self._told_draws(d, delivered_history or [])
        draws = [
            DrawForecast(group_id=f"ewh-{g + 1}", draw_kwh=[float(x) for x in day_draw[step:, m].sum(1)])
            for g, m in enumerate(self.ewh_groups)
        ]
        return ControlRequestCreate(
            interval_start=start,
            p_transformer_measured_kw=float(p_tr_last_kw),
            ewh_states=[
                EwhState(group_id=f"ewh-{g + 1}", soc_kwh=float(soc[m].sum()))
                for g, m in enumerate(self.ewh_groups)
            ],
            pv_forecasts=[
                PvForecast(
                    group_id=f"pv-{s + 1}",
                    p_kw=[float(x) for x in fc[:, s]],
                    p_peak_kw=None if peak is None else [float(x) for x in peak[:, s]],
                    p_scenarios_kw=None if scen is None else [[float(x) for x in sj[:, s]] for sj in scen],
                    p_upper_kw=None if upper is None else [float(x) for x in upper[:, s]],
                )
                for s in range(fc.shape[1])
            ],
            p_load_forecast_kw=[float(x) for x in load_fc],
            ewh_draw_forecasts=draws,
            deadline_s=sc.deadline_s,
            objective="no_dr" if sc.mode == "no_dr" else "dr",
            uncertainty=UncertaintyRequest.model_validate({"mode": sc.uncertainty, "level": sc.chance_level})
            if spread
            else None,
            pv_shed_mode="realtime" if sc.pv_shed_mode == "realtime" else "planned",
        )

    def _draws(self, mean_day_kwh: np.ndarray, d: int) -> np.ndarray:
        """Day ``d``'s hot-water draws: the mean day's (its minutes or steps, or some of them, by heaters)
        [kWh] times the day's season factor."""
        return mean_day_kwh if self.draw_factor is None else mean_day_kwh * self.draw_factor[d]

    def _told_draws(self, d: int, delivered_history: list[np.ndarray]) -> np.ndarray:
        """(144, n) draws per step and heater the controller is told for day ``d`` [kWh]: the true ones
        (``oracle``), or the daily profile scaled to the learned day's demand of each heater."""
        if self.sc.draw_forecast == "oracle":
            return self._draws(self.draw_step_kwh, d)
        history = np.reshape(np.asarray(delivered_history, dtype=float), (-1, self.feeder.n_load_bus))
        day_kwh = learned_daily_kwh(history, self.demand_kwh_day)
        scale = np.divide(
            day_kwh, self.demand_kwh_day, out=np.zeros_like(day_kwh), where=self.demand_kwh_day > 0
        )
        return self.draw_step_kwh * scale[None, :]

    def _plan_steps(self, plan: PlanPublic) -> tuple[np.ndarray, np.ndarray]:
        """The plan's (K, G) heater group states and (K, S) PV limits [kW] per step (``inf``: no limit)."""
        key = id(plan)
        if self._plan_cache is not None and self._plan_cache[0] == key:
            return self._plan_cache[1], self._plan_cache[2]
        by_id = {p.group_id: p for p in plan.ewh}
        on = np.stack(
            [np.asarray(by_id[f"ewh-{g + 1}"].on, dtype=bool) for g in range(len(self.ewh_groups))], axis=1
        )
        pv_by_id = {p.group_id: p for p in plan.pv}
        setpoints = [pv_by_id[f"pv-{s + 1}"].setpoint_kw for s in range(len(self.pv_groups))]
        limit = np.stack(
            [np.array([np.inf if x is None else x for x in sp], dtype=float) for sp in setpoints], axis=1
        )
        self._plan_cache = (key, on, limit, plan)  # the plan is kept so that its id stays its own
        return on, limit

    def _hour_commands(self, plan: PlanPublic | None, d_plan: int | None, d: int, hour: int):
        """(60, G) heater group states and (60, S) PV limits [kW] for ``hour`` from ``plan``."""
        g_n, s_n = len(self.ewh_groups), len(self.pv_groups)
        idle = np.zeros((MINUTES_PER_HOUR, g_n), dtype=bool), np.full((MINUTES_PER_HOUR, s_n), np.inf), False
        if plan is None or d_plan != d:
            return idle
        i0 = hour * STEPS_PER_HOUR - plan.start_step
        if i0 < 0:
            return idle
        on, limit = self._plan_steps(plan)
        steps = slice(i0, i0 + STEPS_PER_HOUR)
        return np.repeat(on[steps], STEP_MIN, axis=0), np.repeat(limit[steps], STEP_MIN, axis=0), True

    def run(self, progress: Callable[[int, int], None] | None = None) -> LoopResult:
        """Run every day of the scenario; ``progress(done_hours, total_hours)`` is called each hour."""
        (result,) = self.run_chunks(None, progress)
        return result

    def run_chunks(
        self, chunk_days: int | None = None, progress: Callable[[int, int], None] | None = None
    ) -> Iterator[LoopResult]:
        """Run every day of the scenario and yield it as consecutive records of ``chunk_days`` days each
        (the last one shorter; ``None``: one record of every day).

        The run is the same whatever the chunks: heater SoC, the guard's hold state, the plan in force and
        the last measured transformer power carry over. Each record holds only its own minutes, so a long
        run of a large feeder summarised chunk by chunk needs memory for one chunk, not for the year; its
        ``ewh_cmd_before`` / ``ewh_applied_before`` are the last minute's states of the chunk before, so
        that switchings across the boundary are counted. Counts and timings are the chunk's own.
        ``progress(done_hours, total_hours)`` is called each hour.
        """
        days = self.days()
        if chunk_days is not None and chunk_days < 1:
            raise ValueError(f"chunk_days must be >= 1, got {chunk_days}")
        step = len(days) if chunk_days is None else chunk_days
        n = self.feeder.n_load_bus
        self.client.register_or_update_feeder(self.feeder_config())
        state = _LoopState(soc=self.soc0.copy(), held=np.zeros(n, dtype=np.int64), total_hours=len(days) * 24)
        for first in range(0, len(days), step):
            yield self._run_days(days[first : first + step], first, state, progress)

    def _run_days(
        self,
        days: range,
        done_days: int,
        state: _LoopState,
        progress: Callable[[int, int], None] | None,
    ) -> LoopResult:
        """The closed loop over ``days`` from ``state`` (updated in place); ``done_days`` days of the run
        come before them."""
        t_wall = time.perf_counter()
        year, sc, cfg = self.year, self.sc, self.config
        n = self.feeder.n_load_bus
        t_len = len(days) * MINUTES_PER_DAY
        blocks: list[PlantMinutes] = []
        cmd_rec = np.zeros((t_len, n), dtype=bool)
        g_mat = cfg.ewh_group_matrix()
        cmd_before, applied_before = state.cmd_last, state.applied_last
        soc, held = state.soc, state.held
        missed = fallback = asked = 0
        solve_s = http_s = pf_s = 0.0
        sources: dict[str, int] = {}
        for di, d in enumerate(days):
            day_date = local_date(year.day_start[d])
            t0 = time.perf_counter()
            prices = year.price_eur_per_mwh[d * 24 : (d + 1) * 24]
            self.client.put_prices(sc.feeder_id, day_date, [float(x) for x in prices])
            http_s += time.perf_counter() - t0
            soc_day_start, heat_day_kwh = soc.copy(), np.zeros(n)
            hour = 0
            while hour < 24:
                if self._asks(hour):
                    asked += 1
                    req = self._request(d, hour, soc, state.p_tr_last_kw, state.delivered_history)
                    t0 = time.perf_counter()
                    try:
                        resp = self.client.control(sc.feeder_id, req)
                    except (TransportError, ServerError):
                        missed += 1
                    else:
                        state.plan, state.plan_day = resp.plan, d
                        diag = resp.diagnostics
                        solve_s += diag.solve_time_s
                        fallback += int(diag.fallback_used)
                        sources[diag.decision_source] = sources.get(diag.decision_source, 0) + 1
                    http_s += time.perf_counter() - t0
                # one plant block up to the next hour at which the controller is asked (the commands of
                # the hours in between are already known; every minute is simulated the same way)
                end = hour + 1
                while end < 24 and not self._asks(end):
                    end += 1
                cmds = [self._hour_commands(state.plan, state.plan_day, d, h) for h in range(hour, end)]
                on_g = np.concatenate([c[0] for c in cmds], axis=0)
                limit = np.concatenate([c[1] for c in cmds], axis=0)
                first_min, end_min = hour * MINUTES_PER_HOUR, end * MINUTES_PER_HOUR  # minutes of the day
                rows = slice(di * MINUTES_PER_DAY + first_min, di * MINUTES_PER_DAY + end_min)
                src = slice(d * MINUTES_PER_DAY + first_min, d * MINUTES_PER_DAY + end_min)
                t0 = time.perf_counter()
                blk = run_block(
                    cfg,
                    self.engine,
                    soc,
                    year.p_load_kw[src],
                    year.q_load_kvar[src],
                    cast(np.ndarray, year.pv_bus_p_kw_per_kwp)[src],
                    cast(np.ndarray, year.pv_bus_q_kvar_per_kwp)[src],
                    self._draws(self.draw_day_kwh[first_min:end_min], d),
                    on_g,
                    limit,
                    guard_held_min=held,
                )
                pf_s += time.perf_counter() - t0
                soc = blk.plant.soc_kwh[-1].copy()
                held = blk.guard_held_min
                heat_day_kwh += blk.plant.ewh_p_kw.sum(axis=0) / MINUTES_PER_HOUR
                blocks.append(blk.plant)
                cmd_rec[rows] = (on_g.astype(np.int8) @ g_mat.astype(np.int8)) > 0
                # the transformer power measured over the last hour
                state.p_tr_last_kw = float(blk.plant.p_transformer_kw[-MINUTES_PER_HOUR:].mean())
                hour = end
                if progress is not None:
                    progress((done_days + di) * 24 + hour, state.total_hours)
            # what a DSO meters of the day: each heater's delivered hot water (heating minus tank gain)
            state.delivered_history.append(delivered_kwh(heat_day_kwh, soc_day_start, soc))
            del state.delivered_history[:-WINDOW_DAYS]
        state.soc, state.held = soc, held
        state.cmd_last = cmd_rec[-1].copy()
        state.applied_last = cmd_rec[-1] | blocks[-1].ewh_guard_on[-1]
        first = days.start * MINUTES_PER_DAY
        sl = slice(first, first + t_len)
        minute_times = year.minute_times[sl]
        price = np.repeat(year.price_eur_per_mwh[days.start * 24 : days.stop * 24], MINUTES_PER_HOUR)
        plant = PlantMinutes.concatenate(blocks)
        return LoopResult(
            scenario=sc,
            kwp_per_household=self.kwp_per_household,
            utc_offset_min=year.utc_offset_min,
            ewh_groups=self.ewh_groups,
            minute_times=minute_times,
            price_eur_per_mwh=price,
            p_load_kw=year.p_load_kw[sl],
            ewh_cmd=cmd_rec,
            plant=plant,
            group_soc_kwh=plant.soc_kwh @ g_mat.T.astype(float),
            soc_max_kwh=cfg.ewh_capacity_kwh,
            ewh_p_rated_kw=cfg.ewh_p_rated_kw,
            control_hours=asked,
            missed_hours=missed,
            fallback_hours=fallback,
            solve_seconds=solve_s,
            http_seconds=http_s,
            powerflow_seconds=pf_s,
            wall_seconds=time.perf_counter() - t_wall,
            decision_sources=sources,
            bus_feeder=bus_feeder(self.feeder),
            ewh_cmd_before=cmd_before,
            ewh_applied_before=applied_before,
        )
