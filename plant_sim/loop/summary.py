"""Yearly (or any period) figures of a closed-loop run (defined in docs/closed_loop.md)."""

from __future__ import annotations

import numpy as np

from plant_sim.loop.closed_loop import LoopResult
from plant_sim.timebase import MINUTES_PER_DAY, MINUTES_PER_HOUR

MIN_PER_H = float(MINUTES_PER_HOUR)


def switches_per_ewh_per_day(
    ewh_cmd: np.ndarray, has_ewh: np.ndarray, n_days: int, before: np.ndarray | None = None
) -> float:
    """Switching actions per heater and day (on and off each count one) [-].

    Parameters
    ----------
    ewh_cmd : (T, n) applied switch state of every bus heater per minute: the controller's command, or
        the command or the guard (``ewh_cmd | ewh_guard_on``) to count the guard's switchings too [bool].
    has_ewh : (n,) which buses have a heater [bool].
    n_days : days covered [-].
    before : (n,) the states in the minute before ``ewh_cmd`` when it continues a run (a switching into
        its first minute counts), else ``None`` [bool].
    """
    cmd = np.asarray(ewh_cmd, dtype=np.int8)
    if before is not None:
        cmd = np.concatenate([np.asarray(before, dtype=np.int8)[None, :], cmd], axis=0)
    cmd = cmd[:, np.asarray(has_ewh, dtype=bool)]
    if cmd.shape[1] == 0 or n_days <= 0:
        return 0.0
    changes = np.abs(np.diff(cmd, axis=0)).sum()
    return float(changes) / cmd.shape[1] / n_days


def full_tank_stop_minutes(res: LoopResult) -> int:
    """Heater-minutes switched on (plan or guard) in which the thermostat cut the element short (tank full).

    The plant follows the command except in these minutes and in the safety thermostat's forced-on minutes
    (``ewh_forced_on``); both are counted in the summary.
    """
    rated = np.asarray(res.ewh_p_rated_kw, dtype=float)[None, :]
    applied = res.ewh_cmd | res.plant.ewh_guard_on
    return int((applied & (rated > 0) & (res.plant.ewh_p_kw < rated - 1e-9)).sum())


def _daily_kwh(p_kw: np.ndarray) -> np.ndarray:
    """(T, n) minute powers [kW] -> (D,) energy of every day over all buses [kWh]."""
    return p_kw.sum(axis=1).reshape(-1, MINUTES_PER_DAY).sum(axis=1) / MIN_PER_H


def _day_labels(res: LoopResult) -> np.ndarray:
    return res.minute_times[::MINUTES_PER_DAY].astype("datetime64[D]").astype(str)


def days_with_violations(res: LoopResult, v_rise_limit_pu: float = 0.03) -> list[dict[str, object]]:
    """Days with minutes over the rise limit: ``[{"date", "minutes"}]`` in time order."""
    per_day = (res.plant.v_rise_max_pu > v_rise_limit_pu).reshape(-1, MINUTES_PER_DAY).sum(axis=1)
    return [
        {"date": str(d), "minutes": int(k)} for d, k in zip(_day_labels(res), per_day, strict=True) if k > 0
    ]


def top_shed_days(res: LoopResult, n: int = 5) -> list[dict[str, object]]:
    """The ``n`` days with the most PV shed: ``[{"date", "shed_kwh", "guard_heater_kwh"}]``, most first."""
    plant = res.plant
    shed = _daily_kwh(plant.shed_planned_kw + plant.shed_realtime_kw)
    guard = _daily_kwh(plant.ewh_p_kw * plant.ewh_guard_on)
    labels = _day_labels(res)
    order = np.argsort(-shed, kind="stable")[:n]
    return [
        {"date": str(labels[i]), "shed_kwh": float(shed[i]), "guard_heater_kwh": float(guard[i])}
        for i in order
        if shed[i] > 0.0
    ]


def summarise(res: LoopResult, has_ewh: np.ndarray, v_rise_limit_pu: float = 0.03) -> dict[str, object]:
    """The summary of a run; every energy in kWh, every cost in EUR, as docs/closed_loop.md defines them.

    ``energy_shed_realtime_kwh`` is the PV the guard shed; ``guard_heater_energy_kwh`` the heaters' energy
    in the minutes the guard had them on (``guard_heater_minutes`` heater-minutes); switches count the
    applied states, the guard's switchings included (``switches_per_ewh_per_day``), and the plan's alone
    (``switches_commanded_per_ewh_per_day``).
    """
    plant = res.plant
    sc = res.scenario
    n_days = plant.p_transformer_kw.shape[0] // MINUTES_PER_DAY
    price_eur_per_kwh = res.price_eur_per_mwh / 1000.0
    consumed_kw = res.p_load_kw.sum(axis=1) + plant.ewh_p_kw.sum(axis=1)
    spot = float((price_eur_per_kwh * consumed_kw).sum() / MIN_PER_H)
    shed_planned = float(plant.shed_planned_kw.sum() / MIN_PER_H)
    shed_rt = float(plant.shed_realtime_kw.sum() / MIN_PER_H)
    shed_total = shed_planned + shed_rt
    shed_cost = sc.c_shed_eur_per_kwh * shed_total
    consumed = float(consumed_kw.sum() / MIN_PER_H)
    pv_fed = float(plant.pv_kw.sum() / MIN_PER_H)
    losses = float(plant.p_loss_kw.sum() / MIN_PER_H)
    pv_avail = float(plant.pv_avail_kw.sum() / MIN_PER_H)
    applied = res.ewh_cmd | plant.ewh_guard_on
    return {
        "mode": sc.mode,
        "penetration_pct": 100.0 * sc.penetration,
        "kwp_per_household": res.kwp_per_household,
        "days": n_days,
        "pv_energy_kwh": pv_avail,
        "pv_fed_in_kwh": pv_fed,
        "energy_shed_kwh": shed_total,
        "energy_shed_planned_kwh": shed_planned,
        "energy_shed_realtime_kwh": shed_rt,
        "energy_shed_pct_of_available": 100.0 * shed_total / pv_avail if pv_avail > 0 else 0.0,
        "guard_heater_minutes": int((plant.ewh_guard_on & (plant.ewh_p_kw > 0)).sum()),
        "guard_heater_energy_kwh": float((plant.ewh_p_kw * plant.ewh_guard_on).sum() / MIN_PER_H),
        "consumption_kwh": consumed,
        "ewh_energy_kwh": float(plant.ewh_p_kw.sum() / MIN_PER_H),
        "penetration_fed_in_pct": 100.0 * pv_fed / consumed if consumed > 0 else 0.0,
        "spot_cost_eur": spot,
        "shed_cost_eur": shed_cost,
        "total_cost_eur": spot + shed_cost,
        "switches_per_ewh_per_day": switches_per_ewh_per_day(
            applied, has_ewh, n_days, res.ewh_applied_before
        ),
        "switches_commanded_per_ewh_per_day": switches_per_ewh_per_day(
            res.ewh_cmd, has_ewh, n_days, res.ewh_cmd_before
        ),
        "max_voltage_rise_pu": float(plant.v_rise_max_pu.max()),
        "min_voltage_pu": float(plant.v_min_pu.min()),
        "violation_minutes": int((plant.v_rise_max_pu > v_rise_limit_pu).sum()),
        "violation_node_minutes": int(plant.n_nodes_over_limit.sum()),
        "days_with_violations": days_with_violations(res, v_rise_limit_pu),
        "top_shed_days": top_shed_days(res),
        "losses_kwh": losses,
        "losses_pct": 100.0 * losses / consumed if consumed > 0 else 0.0,
        "min_transformer_power_kw": float(plant.p_transformer_kw.min()),
        "max_transformer_power_kw": float(plant.p_transformer_kw.max()),
        "unmet_hot_water_kwh": float(plant.unmet_hot_water_kwh.sum()),
        "forced_on_minutes": int(plant.ewh_forced_on.sum()),
        "full_tank_stop_minutes": full_tank_stop_minutes(res),
        "control_hours": res.control_hours,
        "missed_control_hours": res.missed_hours,
        "fallback_hours": res.fallback_hours,
        "decision_sources": dict(res.decision_sources),
        "solve_seconds": res.solve_seconds,
        "http_seconds": res.http_seconds,
        "powerflow_seconds": res.powerflow_seconds,
        "wall_seconds": res.wall_seconds,
    }
