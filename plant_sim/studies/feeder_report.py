"""The feeder report: calibration of the reference year and feeder, and the first row of Table I.

Pure computation over a :class:`~plant_sim.inputs.reference_data.ReferenceYear` and a
:class:`~plant_sim.grid.feeder.Feeder`; the CLI prints and plots it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, cast

import numpy as np

from plant_sim.devices.ewh import EwhParams
from plant_sim.grid.feeder import Feeder
from plant_sim.grid.network_model import network_from_feeder
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.inputs.reference_data import ReferenceYear
from plant_sim.studies.backflow_limit import derive_backflow_limit, derive_backflow_limits
from plant_sim.studies.dachcz import (
    DACHCZ_RISE_LIMIT_PU,
    dachcz_hosting_capacity,
    penetration,
)
from plant_sim.timebase import DAYS_PER_YEAR, HOURS_PER_YEAR, MINUTES_PER_DAY, local_datetime

#: Penetrations simulated to derive the backflow limit (docs/decisions.md #5) [-].
DEFAULT_P_MIN_PENETRATIONS: tuple[float, ...] = (0.4, 0.6, 0.8, 1.0)


def limit_penetrations(dachcz: float) -> tuple[float, ...]:
    """PV penetrations the backflow limit is derived from on a feeder with DACHCZ capacity ``dachcz`` [-].

    :data:`DEFAULT_P_MIN_PENETRATIONS` where the DACHCZ capacity is at most their lowest (the reference
    feeder: 28.6 %); on a stronger feeder the same multiples of its DACHCZ capacity (lowest = DACHCZ), since
    below it no minute can exceed the rise limit.
    """
    scale = max(1.0, float(dachcz) / DEFAULT_P_MIN_PENETRATIONS[0])
    return tuple(p * scale for p in DEFAULT_P_MIN_PENETRATIONS)


@dataclass(frozen=True)
class FeederReport:
    """Calibration figures of the embedded data and feeder (docs/calibration.md).

    Attributes
    ----------
    pv_capacity_factor : annual PV kWh / (kWp x 8760 h) [-].
    consumption_kwh_per_household_year : passive + water heating, per household, annualised [kWh].
    passive_kwh_per_household_year : passive load only [kWh].
    hot_water_kwh_per_household_day : water-heating energy per household and day [kWh].
    peak_load_kw : yearly 1-minute peak of the summed passive load [kW].
    peak_load_time : when it happened (RFC 3339, local standard time).
    peak_load_with_ewh_kw : yearly 1-minute peak of passive load + EWHs on the no-DR schedule [kW].
    design_peak_kw : passive peak + every EWH at rated power at once [kW] (the coincident worst case
        the controller's ``p_max_kw`` guards against; compare with the paper's 220 kVA).
    min_voltage_pu_at_peak : lowest node voltage at the minute of ``peak_load_with_ewh_kw``, no PV [p.u.].
    min_voltage_pu_at_p_max : lowest node voltage with ``p_max_kw`` spread evenly over the load buses at
        the load power factor, no PV [p.u.].
    min_voltage_pu_year_no_pv : lowest node voltage over the whole year without PV [p.u.].
    dachcz_kwp_per_bus, dachcz_kwp_per_household : DACHCZ hosting capacity [kWp].
    dachcz_hosting_capacity_pct : the same as an energy penetration [%].
    losses_pct_at_zero_pv : yearly line losses / energy delivered, no PV, EWHs on the no-DR schedule [%].
    p_min_kw : derived backflow limit [kW]; see docs/decisions.md #5.
    p_min_penetrations_pct : penetrations simulated for it [%].
    p_min_violating_minutes : minutes above the rise limit pooled over those runs [-].
    p_min_quantile : share of the violating minutes allowed above ``p_min_kw`` [-] (0: the safe limit).
    pv_minute_model : how the year's PV minutes and buses were made.
    p_min_kw_by_pv_minute_model : ``p_min_kw`` derived the same way for every PV minute model given [kW].
    p_min_head_kw : the backflow limit of each outgoing feeder head, derived the same way per feeder (power
        into the feeder, highest rise on its buses), by head bus id [kW]: the limits of controller mode
        ``feeder_heads`` (``pvdr simulate --controller-mode feeder_heads --p-min-head-kw``).
    dropped_days : days dropped by the missing-data rule: ISO date and reasons.
    filled_minutes : minutes interpolated per series [-].
    data_start : first timestamp of the reference year (RFC 3339).
    n_days : days simulated [-].
    """

    pv_capacity_factor: float
    consumption_kwh_per_household_year: float
    passive_kwh_per_household_year: float
    hot_water_kwh_per_household_day: float
    peak_load_kw: float
    peak_load_time: str
    peak_load_with_ewh_kw: float
    design_peak_kw: float
    min_voltage_pu_at_peak: float
    min_voltage_pu_at_p_max: float
    min_voltage_pu_year_no_pv: float
    dachcz_kwp_per_bus: float
    dachcz_kwp_per_household: float
    dachcz_hosting_capacity_pct: float
    losses_pct_at_zero_pv: float
    p_min_kw: float
    p_min_penetrations_pct: list[float]
    p_min_violating_minutes: int
    p_min_quantile: float
    pv_minute_model: str
    p_min_kw_by_pv_minute_model: dict[str, float]
    p_min_head_kw: dict[str, float]
    dropped_days: list[dict[str, Any]]
    filled_minutes: dict[str, int]
    data_start: str
    n_days: int
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _limit_inputs(
    year: ReferenceYear, ewh_kw: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The year's load with the heaters (kW), reactive load (kvar) and PV per kWp (kW, kvar) per bus, each
    (T, n): the inputs of the backflow-limit derivation."""
    return (
        year.p_load_kw + ewh_kw,
        year.q_load_kvar,
        cast(np.ndarray, year.pv_bus_p_kw_per_kwp),
        cast(np.ndarray, year.pv_bus_q_kvar_per_kwp),
    )


def _rfc3339(t: np.datetime64, utc_offset_min: int) -> str:
    # The stored times are local standard time; interpret them in that fixed offset.
    return local_datetime(t, utc_offset_min).isoformat()


def build_feeder_report(
    year: ReferenceYear,
    feeder: Feeder,
    ewh_kw: np.ndarray,
    *,
    ewh_params: EwhParams | None = None,
    p_min_penetrations: Sequence[float] | None = None,
    p_min_quantile: float = 0.0,
    rise_limit_pu: float = DACHCZ_RISE_LIMIT_PU,
    p_max_kw: float = 220.0,
    other_years: Mapping[str, ReferenceYear] | None = None,
    progress: Callable[[str], None] | None = None,
) -> FeederReport:
    """Compute the feeder report.

    Parameters
    ----------
    year : the reference year (or the user's data).
    feeder : the feeder; its load buses must match ``year``'s columns.
    ewh_kw : heater power per bus and minute on the no-DR schedule, shape (T, n_load_bus) [kW]
        (:func:`plant_sim.loop.no_dr_schedule.no_dr_schedule`).
    ewh_params : EWH parameters of that schedule (default: the reference EWHs,
        :class:`~plant_sim.devices.ewh.EwhParams`).
    p_min_penetrations : PV penetrations simulated to derive ``p_min_kw`` [-]; default
        :data:`DEFAULT_P_MIN_PENETRATIONS`, scaled up on a feeder whose DACHCZ capacity lies above their
        lowest (:func:`limit_penetrations`), so that the years simulated reach the rise limit there too.
    p_min_quantile : share of the violating minutes allowed above ``p_min_kw`` [-] (0: the safe limit).
    rise_limit_pu : voltage-rise limit [p.u.].
    p_max_kw : the controller's transformer limit (the paper's yearly peak, 220 kVA) [kW].
    other_years : the same data under other PV minute models, by model name: ``p_min_kw`` is derived for
        each too (``p_min_kw_by_pv_minute_model``).
    progress : called with a short message before each long step (the CLI prints it).

    Returns
    -------
    FeederReport
    """
    say = progress or (lambda _msg: None)
    params = ewh_params or EwhParams()
    if year.p_load_kw.shape[1] != feeder.n_load_bus:
        raise ValueError(f"the data has {year.p_load_kw.shape[1]} load buses, the feeder {feeder.n_load_bus}")
    n_households = float(feeder.households.sum())
    year_scale = DAYS_PER_YEAR / year.n_days
    cf = float(np.mean(year.pv_p_kw_per_kwp))
    passive_kwh = float(year.p_load_kw.sum()) / 60.0 * year_scale / n_households
    hw_kwh_day = float(params.demand_kwh_per_household_day)
    consumption = passive_kwh + hw_kwh_day * DAYS_PER_YEAR

    if np.shape(ewh_kw) != year.p_load_kw.shape:
        raise ValueError(f"ewh_kw must have shape {year.p_load_kw.shape}, got {np.shape(ewh_kw)}")
    engine = PowerFlowEngine(feeder)

    p_total = year.p_load_kw.sum(axis=1)
    i_peak = int(np.argmax(p_total))
    peak_kw = float(p_total[i_peak])
    minute_times = year.day_start[:, None] + np.arange(MINUTES_PER_DAY).astype("timedelta64[m]")[None, :]
    peak_time = _rfc3339(minute_times.ravel()[i_peak], year.utc_offset_min)

    say("power flow: year without PV")
    p_no_pv = year.p_load_kw + ewh_kw
    pf0 = engine.run(p_no_pv, year.q_load_kvar, keep_v=False)
    losses_pct = 100.0 * float(pf0.p_loss_kw.sum()) / float(p_no_pv.sum())
    p_with_ewh = p_no_pv.sum(axis=1)
    i_peak_ewh = int(np.argmax(p_with_ewh))
    v_min_peak = float(pf0.v_min_pu[i_peak_ewh])
    v_min_year = float(pf0.v_min_pu.min())
    design_peak = peak_kw + float(params.p_rated_kw * feeder.has_ewh.sum())
    # p_max spread evenly over the households, at the data's mean load power factor.
    q_per_p = float(year.q_load_kvar.sum() / year.p_load_kw.sum())
    p_even = p_max_kw * feeder.households / feeder.households.sum()
    v_min_p_max = float(engine.run(p_even[None, :], q_per_p * p_even[None, :], keep_v=False).v_min_pu[0])

    say("DACHCZ hosting capacity")
    dachcz = dachcz_hosting_capacity(feeder, rise_limit_pu=rise_limit_pu)
    dachcz_pct = 100.0 * penetration(dachcz.kwp_per_household, cf, consumption)

    if p_min_penetrations is None:
        p_min_penetrations = limit_penetrations(dachcz_pct / 100.0)
    kwp = [feeder.pv_kwp_per_bus(pen * consumption / (HOURS_PER_YEAR * cf)) for pen in p_min_penetrations]
    say(f"backflow limits: {len(kwp)} years with PV ({year.pv_minute_model} minute model)")
    network = network_from_feeder(feeder)
    limit, heads = derive_backflow_limits(
        engine,
        *_limit_inputs(year, ewh_kw),
        kwp,
        network.feeder_of_bus[network.bus_ids != network.slack_bus],
        rise_limit_pu,
        quantile=p_min_quantile,
        say=say,
    )

    by_model = {year.pv_minute_model: limit.p_min_kw}
    for model, other in (other_years or {}).items():
        say(f"backflow limit with the {model} PV minute model")
        by_model[model] = derive_backflow_limit(
            engine, *_limit_inputs(other, ewh_kw), kwp, rise_limit_pu, quantile=p_min_quantile
        ).p_min_kw

    gaps = year.gap_report
    return FeederReport(
        pv_capacity_factor=cf,
        consumption_kwh_per_household_year=consumption,
        passive_kwh_per_household_year=passive_kwh,
        hot_water_kwh_per_household_day=hw_kwh_day,
        peak_load_kw=peak_kw,
        peak_load_time=peak_time,
        peak_load_with_ewh_kw=float(p_with_ewh[i_peak_ewh]),
        design_peak_kw=design_peak,
        min_voltage_pu_at_peak=v_min_peak,
        min_voltage_pu_at_p_max=v_min_p_max,
        min_voltage_pu_year_no_pv=v_min_year,
        dachcz_kwp_per_bus=float(dachcz.kwp_per_pv_bus),
        dachcz_kwp_per_household=float(dachcz.kwp_per_household),
        dachcz_hosting_capacity_pct=dachcz_pct,
        losses_pct_at_zero_pv=losses_pct,
        p_min_kw=limit.p_min_kw,
        p_min_penetrations_pct=[100.0 * p for p in p_min_penetrations],
        p_min_violating_minutes=limit.n_violating_minutes,
        p_min_quantile=float(p_min_quantile),
        pv_minute_model=year.pv_minute_model,
        p_min_kw_by_pv_minute_model=by_model,
        p_min_head_kw={str(int(b)): h.p_min_kw for b, h in zip(network.head_bus_ids, heads, strict=True)},
        dropped_days=[{"date": str(d.date), "reasons": list(d.reasons)} for d in gaps.dropped_days],
        filled_minutes={k: int(v) for k, v in gaps.filled_minutes.items()},
        data_start=_rfc3339(year.day_start[0], year.utc_offset_min),
        n_days=int(year.n_days),
    )
