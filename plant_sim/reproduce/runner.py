"""Run one :class:`~plant_sim.reproduce.scenarios.Task` and return its summary (a JSON-able dict).

``kind="loop"``: the closed loop of :mod:`plant_sim.closed_loop` against a fresh in-process controller
(:func:`api.inprocess.direct_client`: the service layer without HTTP, the same answers as over HTTP at
half the overhead per request, tested in ``tests/api/test_inprocess.py``) for every block of days,
summarised by :func:`plant_sim.summary.summarise` and combined over the blocks (:func:`combine_summaries`).

``kind="load_correlation"``: the hosting capacity "by load correlation" (SPEC §5) needs the actual load
and PV with the EWHs on the no-DR schedule and no guard, so that violations are counted. In ``no_dr`` mode
the controller ignores PV and the transformer limits (``controller.problem``: ``ignore_grid``) and with
the guard off the plant never touches PV, so the heaters' power does not depend on the penetration. The
runner therefore simulates the no-DR closed loop once per process and block set (at zero PV, memoised)
and each penetration step is one vectorised power flow over the daylight minutes (PV adds no rise at
night). ``tests/plant_sim/test_reproduce.py`` checks that this equals the full closed loop.

This module is what a Dask worker imports: it holds no state besides the per-process memo.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from plant_sim.reproduce.scenarios import Task

#: Summary fields that add up over blocks.
_EXTENSIVE = (
    "pv_energy_kwh",
    "pv_fed_in_kwh",
    "energy_shed_kwh",
    "energy_shed_planned_kwh",
    "energy_shed_realtime_kwh",
    "consumption_kwh",
    "ewh_energy_kwh",
    "spot_cost_eur",
    "shed_cost_eur",
    "total_cost_eur",
    "violation_minutes",
    "violation_node_minutes",
    "losses_kwh",
    "unmet_hot_water_kwh",
    "forced_on_minutes",
    "full_tank_stop_minutes",
    "control_hours",
    "missed_control_hours",
    "fallback_hours",
    "solve_seconds",
    "http_seconds",
    "powerflow_seconds",
    "wall_seconds",
)


@functools.lru_cache(maxsize=2)
def _feeder():
    from plant_sim.feeder_io import load_reference_feeder

    return load_reference_feeder()


def _year(data_seed: int):
    from plant_sim.reference_data import load_reference_year

    return load_reference_year(seed=data_seed)


def combine_summaries(parts: list[dict[str, object]]) -> dict[str, object]:
    """Combine per-block summaries into one (sums, day-weighted means, extremes).

    Parameters
    ----------
    parts : summaries of :func:`plant_sim.summary.summarise`, one per block.

    Returns
    -------
    dict
        Extensive quantities summed; ``switches_per_ewh_per_day`` weighted by days; ``losses_pct`` and
        ``penetration_fed_in_pct`` recomputed from the sums; voltage and transformer extremes over all.
    """
    if not parts:
        raise ValueError("no summaries to combine")
    out: dict[str, object] = dict(parts[0])
    days = sum(int(p["days"]) for p in parts)
    out["days"] = days
    for k in _EXTENSIVE:
        if k in out:
            out[k] = sum(p[k] for p in parts)
    out["switches_per_ewh_per_day"] = sum(p["switches_per_ewh_per_day"] * p["days"] for p in parts) / days
    out["max_voltage_rise_pu"] = max(p["max_voltage_rise_pu"] for p in parts)
    out["min_voltage_pu"] = min(p["min_voltage_pu"] for p in parts)
    out["min_transformer_power_kw"] = min(p["min_transformer_power_kw"] for p in parts)
    out["max_transformer_power_kw"] = max(p["max_transformer_power_kw"] for p in parts)
    cons = float(out["consumption_kwh"])
    out["losses_pct"] = 100.0 * float(out["losses_kwh"]) / cons if cons > 0 else 0.0
    out["penetration_fed_in_pct"] = 100.0 * float(out["pv_fed_in_kwh"]) / cons if cons > 0 else 0.0
    sources: dict[str, int] = {}
    for p in parts:
        for k, v in dict(p.get("decision_sources", {})).items():
            sources[k] = sources.get(k, 0) + int(v)
    out["decision_sources"] = sources
    out["blocks"] = len(parts)
    return out


def _loop_results(task: Task, **override: object):
    """Yield the :class:`~plant_sim.closed_loop.LoopResult` of every block of ``task``."""
    from api.inprocess import direct_client
    from plant_sim.closed_loop import ClosedLoop, Scenario

    year, feeder = _year(task.data_seed), _feeder()
    params = {**task.params, **override}
    with direct_client() as client:
        for start_day, n_days in task.blocks:
            sc = Scenario(**params, start_day=start_day, n_days=n_days)
            yield ClosedLoop(year, feeder, sc, client).run()


def run_loop(task: Task) -> dict[str, object]:
    """Closed loop over every block of ``task``; the combined summary."""
    from plant_sim.summary import summarise

    feeder = _feeder()
    parts = [summarise(res, feeder.has_ewh) for res in _loop_results(task)]
    return combine_summaries(parts)


@functools.lru_cache(maxsize=4)
def no_dr_schedule(task_no_pv: Task) -> tuple[np.ndarray, np.ndarray, float]:
    """EWH power of the no-DR schedule over the task's blocks (memoised per process).

    Parameters
    ----------
    task_no_pv : a ``loop`` task in mode ``no_dr`` with the guard off (penetration ignored).

    Returns
    -------
    (minute_index, ewh_p_kw, switches_per_ewh_per_day)
        Row indices of the year's minutes covered, shape (T,); EWH power per bus there, shape (T, n)
        [kW]; the schedule's switching count [-].
    """
    from plant_sim.summary import switches_per_ewh_per_day

    feeder = _feeder()
    rows, ewh, switches, days = [], [], 0.0, 0
    for (start_day, n_days), res in zip(
        task_no_pv.blocks, _loop_results(task_no_pv, penetration=0.0), strict=True
    ):
        rows.append(np.arange(start_day * 1440, (start_day + n_days) * 1440))
        ewh.append(res.ewh_p_kw)
        switches += switches_per_ewh_per_day(res.ewh_cmd, feeder.has_ewh, n_days) * n_days
        days += n_days
    return np.concatenate(rows), np.concatenate(ewh), switches / days


def run_load_correlation(task: Task, v_rise_limit_pu: float = 0.03) -> dict[str, object]:
    """Voltage-rise violations with actual load and PV, EWHs on the no-DR schedule, no guard.

    Returns
    -------
    dict
        ``violation_minutes`` (minutes with any node above the limit), ``violation_node_minutes``,
        ``max_voltage_rise_pu``, ``min_transformer_power_kw``, ``kwp_per_household``,
        ``switches_per_ewh_per_day`` of the schedule, ``pv_energy_kwh``, ``days``.
    """
    from plant_sim.dachcz import kwp_per_household_at_penetration
    from plant_sim.powerflow import PowerFlowEngine

    year, feeder = _year(task.data_seed), _feeder()
    params = task.params
    base = {k: v for k, v in params.items() if k != "penetration"}
    base.update(mode="no_dr", guard=False)
    sched_task = Task("loop", tuple(sorted(base.items())), task.blocks, task.data_seed)
    rows, ewh_kw, switches = no_dr_schedule(sched_task)
    households = feeder.households.astype(float)
    cons = year.passive_kwh_per_household_year + 365.0 * _ewh_demand_kwh_per_household_day()
    kwp_hh = kwp_per_household_at_penetration(float(params["penetration"]), year.capacity_factor, cons)
    kwp_bus = kwp_hh * households * (feeder.pv_share > 0)
    pv = np.asarray(year.pv_p_kw_per_kwp)[rows]
    day = pv > 0
    p_kw = (np.asarray(year.p_load_kw)[rows] + ewh_kw)[day] - pv[day, None] * kwp_bus[None, :]
    q_kvar = (
        np.asarray(year.q_load_kvar)[rows][day]
        - np.asarray(year.pv_q_kvar_per_kwp)[rows][day, None] * (kwp_bus[None, :])
    )
    engine = PowerFlowEngine(feeder)
    res = engine.run(p_kw, q_kvar, keep_v=True)
    rise = np.asarray(res.v_pu, dtype=float) - feeder.v_slack_pu
    over = rise > v_rise_limit_pu
    return {
        "penetration_pct": 100.0 * float(params["penetration"]),
        "kwp_per_household": kwp_hh,
        "days": int(sum(n for _, n in task.blocks)),
        "violation_minutes": int((res.max_rise_pu > v_rise_limit_pu).sum()),
        "violation_node_minutes": int(over.sum()),
        "max_voltage_rise_pu": float(res.max_rise_pu.max()) if res.max_rise_pu.size else 0.0,
        "min_transformer_power_kw": float(res.p_slack_kw.min()) if res.p_slack_kw.size else 0.0,
        "pv_energy_kwh": float(pv.sum() * kwp_bus.sum() / 60.0),
        "switches_per_ewh_per_day": switches,
    }


def _ewh_demand_kwh_per_household_day() -> float:
    from plant_sim.ewh import EwhParams

    return float(EwhParams().demand_kwh_per_household_day)


def run_task(task: Task) -> dict[str, object]:
    """Run ``task`` and return its summary; every value is a JSON number, string, list or dict."""
    if task.kind == "loop":
        out = run_loop(task)
    elif task.kind == "load_correlation":
        out = run_load_correlation(task)
    else:  # pragma: no cover - Task validates its kind
        raise ValueError(task.kind)
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}
