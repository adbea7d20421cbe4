"""Run one :class:`~plant_sim.reproduce.scenarios.Task` and return its summary (a JSON-able dict).

``kind="loop"``: the closed loop of :mod:`plant_sim.loop.closed_loop` against a fresh controller opened by the
caller's client factory (:data:`api.client.ClientFactory`; the ``pvdr reproduce`` command passes
:func:`api.inprocess.direct_client`: the service layer without HTTP, the same answers as over HTTP at
half the overhead per request, tested in ``tests/api/test_inprocess.py``) for every block of days,
summarised by :func:`plant_sim.loop.summary.summarise` and combined over the blocks
(:func:`combine_summaries`).

``kind="load_correlation"``: the hosting capacity "by load correlation" needs the actual load and PV
with the EWHs on the no-DR schedule and no guard, so that violations are counted. In ``no_dr`` mode the
controller ignores PV and the transformer limits (``controller.problem``: ``ignore_grid``) and with the
guard off the plant never touches PV, so the heaters' power does not depend on the penetration
(:mod:`plant_sim.loop.no_dr_schedule`). The runner therefore simulates the no-DR closed loop once per
process and block set (at zero PV, memoised) and each penetration step is one vectorised power flow over the
daylight minutes (PV adds no rise at night). ``tests/plant_sim/reproduce/test_reproduce.py`` checks that
this equals the full closed loop.

``kind="backflow_limit"``: the backflow limit ``p_min_kw`` derived for the task's PV minute model with
the same no-DR schedule (:func:`plant_sim.studies.backflow_limit.derive_backflow_limit`,
docs/decisions.md #5).

Scenario fields besides :class:`~plant_sim.loop.closed_loop.Scenario`'s: ``ewh_demand_kwh_per_household_day``
(the heaters' daily hot-water energy, and with it their tanks), ``ewh_p_rated_kw`` and ``ewh_storage_h``
(each heater's power and its tank in hours of its average demand), for ``backflow_limit``
``p_min_quantile``, and ``solver_mip_max_nodes``, the solver's work limit: a setting of the controller
service, so a task with it opens its client factory with service settings (as
:func:`api.inprocess.direct_client` takes them): the work limit, and the task's ``deadline_s`` as the
service's default and largest deadline (the work-limited reproduction's deadline is a backstop above
the service's usual 60 s maximum).

This module is what a Dask worker imports: it holds no state besides the per-process memo.
"""

from __future__ import annotations

import functools
import json
import math
import threading
from collections import OrderedDict
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

import numpy as np

from api.client import ControllerApi
from plant_sim.devices.ewh import EWH_FIELDS, ewh_params_from_fields
from plant_sim.reproduce.scenarios import Task

#: Opens a controller (an :data:`api.client.ClientFactory`); keyword arguments, when given, are settings
#: of the controller service (:class:`api.settings.Settings` fields), as :func:`api.inprocess.direct_client`
#: takes them.
ClientFactory = Callable[..., AbstractContextManager[ControllerApi]]

#: Task fields that configure the controller service rather than the closed loop.
_SERVICE_FIELDS = ("solver_mip_max_nodes",)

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
    "guard_heater_minutes",
    "guard_heater_energy_kwh",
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
def _feeder(text: str = ""):
    """The feeder of a task: the reference (``""``) or the one its feeder-file JSON ``text`` describes."""
    from plant_sim.grid.feeder_io import feeder_from_dict, load_reference_feeder

    return load_reference_feeder() if not text else feeder_from_dict(json.loads(text), "task feeder")


def _year(data_seed: int, pv_minute_model: str, feeder_text: str = "", data_text: str = ""):
    """The year of a task: the embedded year (mapped onto its feeder's households and rooftops if not the
    reference) or, with ``data_text`` (:meth:`~plant_sim.inputs.feeder_year.UserFiles.to_text`), the
    user's own files on its feeder (each kept in memory by
    :func:`~plant_sim.inputs.feeder_year.year_on_feeder`)."""
    from plant_sim.inputs.feeder_year import UserFiles, year_on_feeder

    return year_on_feeder(
        _feeder(feeder_text) if feeder_text else None,
        seed=data_seed,
        pv_minute_model=pv_minute_model,
        files=UserFiles.from_text(data_text) if data_text else None,
    )


def _task_year(task: Task):
    """:func:`_year` of ``task``."""
    return _year(task.data_seed, task.pv_minute_model, task.feeder, task.data)


def _scenario_kwargs(params: dict[str, Any]) -> dict[str, Any]:
    """Task scenario fields -> :class:`~plant_sim.loop.closed_loop.Scenario` keyword arguments."""
    drop = (*EWH_FIELDS, "p_min_quantile", *_SERVICE_FIELDS)
    out = {k: v for k, v in params.items() if k not in drop}
    out["ewh"] = ewh_params_from_fields(params)
    return out


def _open_controller(
    client_factory: ClientFactory, params: dict[str, Any]
) -> AbstractContextManager[ControllerApi]:
    """The controller of a task: ``client_factory`` with the task's service settings, if it has a work
    limit (the limit; its deadline as the service's default and largest), else without arguments."""
    nodes = params.get("solver_mip_max_nodes")
    if nodes is None:
        return client_factory()
    service: dict[str, Any] = {"solver_mip_max_nodes": int(nodes)}
    if params.get("deadline_s") is not None:
        service["deadline_default_s"] = service["deadline_max_s"] = float(params["deadline_s"])
    return client_factory(**service)


def combine_summaries(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """Combine per-block summaries into one (sums, day-weighted means, extremes).

    Parameters
    ----------
    parts : summaries of :func:`plant_sim.loop.summary.summarise`, one per block.

    Returns
    -------
    dict
        Extensive quantities summed; ``switches_per_ewh_per_day`` weighted by days; ``losses_pct`` and
        ``penetration_fed_in_pct`` recomputed from the sums; voltage and transformer extremes over all.
    """
    if not parts:
        raise ValueError("no summaries to combine")
    out: dict[str, Any] = dict(parts[0])
    days = sum(int(p["days"]) for p in parts)
    out["days"] = days
    for k in _EXTENSIVE:
        if k in out:
            out[k] = sum(p[k] for p in parts)
    for k in ("switches_per_ewh_per_day", "switches_commanded_per_ewh_per_day"):
        if k in out:
            out[k] = sum(p[k] * p["days"] for p in parts) / days
    avail = float(out.get("pv_energy_kwh", 0.0))
    if "energy_shed_pct_of_available" in out:
        shed = float(out["energy_shed_kwh"])
        out["energy_shed_pct_of_available"] = 100.0 * shed / avail if avail > 0 else 0.0
    if "days_with_violations" in out:
        out["days_with_violations"] = [d for p in parts for d in p["days_with_violations"]]
    if "top_shed_days" in out:
        top = [d for p in parts for d in p["top_shed_days"]]
        out["top_shed_days"] = sorted(top, key=lambda d: -float(d["shed_kwh"]))[:5]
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
    if "linear_rise_in_violations" in out:
        from plant_sim.loop.linear_check import combine

        out["linear_rise_in_violations"] = combine([p["linear_rise_in_violations"] for p in parts])
    return out


def _loop_chunks(task: Task, client_factory: ClientFactory, **override: Any):
    """Yield ``(block, record)`` for every record (:class:`~plant_sim.loop.closed_loop.LoopResult`) of
    :data:`~plant_sim.loop.closed_loop.CHUNK_DAYS` days of every block of ``task``, in order: a block's
    memory is that of one record, whatever its length."""
    from plant_sim.loop.closed_loop import CHUNK_DAYS, ClosedLoop, Scenario

    year, feeder = _task_year(task), _feeder(task.feeder)
    params = _scenario_kwargs({**task.params, **override})
    with _open_controller(client_factory, task.params) as client:
        for b, (start_day, n_days) in enumerate(task.blocks):
            sc = Scenario(**params, start_day=start_day, n_days=n_days)
            for res in ClosedLoop(year, feeder, sc, client).run_chunks(CHUNK_DAYS):
                yield b, res
                del res  # not held while the next record is built


def run_loop(task: Task, client_factory: ClientFactory) -> dict[str, Any]:
    """Closed loop over every block of ``task`` against a controller of ``client_factory``; the combined
    summary (``blocks``: the task's blocks). In the ``voltage`` controller mode each block's summary has
    the linear model's check over the block's minutes over the limit
    (:func:`~plant_sim.loop.linear_check.linear_rise_in_violations`, from those minutes of all its
    records)."""
    from plant_sim.loop.linear_check import linear_rise_in_violations
    from plant_sim.loop.plant import V_RISE_LIMIT_PU
    from plant_sim.loop.summary import summarise

    feeder = _feeder(task.feeder)
    voltage = task.params.get("controller_mode") == "voltage"
    parts: list[list[dict[str, Any]]] = [[] for _ in task.blocks]
    # the minutes over the limit of each block: net injections (m, n) [kW] and highest rises (m,) [p.u.]
    over_inj: list[list[np.ndarray]] = [[] for _ in task.blocks]
    over_rise: list[list[np.ndarray]] = [[] for _ in task.blocks]
    for b, res in _loop_chunks(task, client_factory):
        parts[b].append(summarise(res, feeder.has_ewh))
        if voltage:
            over = res.plant.v_rise_max_pu > V_RISE_LIMIT_PU
            p_inj = res.plant.pv_kw[over] - res.p_load_kw[over] - res.plant.ewh_p_kw[over]
            over_inj[b].append(p_inj)
            over_rise[b].append(res.plant.v_rise_max_pu[over])
        del res
    blocks = [combine_summaries(chunks) for chunks in parts]
    if voltage:  # how close the plan's linear model came in the minutes over the limit
        for b, block in enumerate(blocks):
            block["linear_rise_in_violations"] = linear_rise_in_violations(
                np.concatenate(over_inj[b]), np.concatenate(over_rise[b]), feeder, V_RISE_LIMIT_PU
            )
    return combine_summaries(blocks)


#: The no-DR schedules this process has run, newest last: ``(schedule task, client factory) -> result``
#: (read-only arrays), guarded by :data:`_SCHEDULES_LOCK` (a Dask worker may run tasks in threads).
_SCHEDULES: OrderedDict[tuple[Task, ClientFactory], tuple[np.ndarray, np.ndarray, float]] = OrderedDict()
_SCHEDULES_KEPT = 4
_SCHEDULES_LOCK = threading.Lock()


def no_dr_schedule(
    task_no_pv: Task, client_factory: ClientFactory, year: Any = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """EWH power of the no-DR schedule over the task's blocks (memoised per process).

    Parameters
    ----------
    task_no_pv : a ``loop`` task in mode ``no_dr`` with the guard off (penetration ignored), as
        :func:`_schedule_task` makes it.
    client_factory : opens the controller the schedule is asked from.
    year : the data to run it on: the task's data under any PV minute model (the schedule runs at zero PV,
        so every model gives the same schedule, bit for bit; a caller passes the year it already holds
        rather than have another model's year built). Default: the task's own.

    Returns
    -------
    (minute_index, ewh_p_kw, switches_per_ewh_per_day)
        Row indices of the year's minutes covered, shape (T,); EWH power per bus there, shape (T, n)
        [kW]; the schedule's switching count [-]. The arrays are read-only (shared by the memo).
    """
    from plant_sim.loop.no_dr_schedule import no_dr_schedule as run_schedule

    key = (task_no_pv, client_factory)
    with _SCHEDULES_LOCK:
        if key in _SCHEDULES:
            _SCHEDULES.move_to_end(key)
            return _SCHEDULES[key]
    year = _task_year(task_no_pv) if year is None else year
    feeder = _feeder(task_no_pv.feeder)
    if year.p_load_kw.shape[1] != feeder.n_load_bus:
        raise ValueError(
            f"the year given for the no-DR schedule has {year.p_load_kw.shape[1]} buses, its feeder "
            f"{feeder.n_load_bus}"
        )
    p = task_no_pv.params
    with client_factory() as client:
        sched = run_schedule(
            year,
            feeder,
            client,
            blocks=task_no_pv.blocks,
            ewh=ewh_params_from_fields(p),
            seed=int(p.get("seed", 0)),
            p_min_kw=float(p.get("p_min_kw", -150.0)),
            p_max_kw=float(p.get("p_max_kw", 220.0)),
        )
    for a in (sched.minute_index, sched.ewh_p_kw):
        a.setflags(write=False)
    out = (sched.minute_index, sched.ewh_p_kw, sched.switches_per_ewh_per_day)
    with _SCHEDULES_LOCK:
        _SCHEDULES[key] = out
        while len(_SCHEDULES) > _SCHEDULES_KEPT:
            _SCHEDULES.popitem(last=False)
    return out


#: The no-DR schedule runs at zero PV, so it does not depend on the PV minute model: its task names one
#: model for all (so that one schedule serves every model), and runs on whichever year the caller holds.
SCHEDULE_PV_MINUTE_MODEL = "interpolated"


def _schedule_task(task: Task) -> Task:
    """The no-DR schedule task of a load-correlation or backflow-limit task (PV and limits ignored)."""
    params = task.params
    base: dict[str, Any] = {k: params[k] for k in ("seed", *EWH_FIELDS) if k in params}
    base.update(mode="no_dr", guard=False)
    return Task(
        "loop",
        tuple(sorted(base.items())),
        task.blocks,
        task.data_seed,
        SCHEDULE_PV_MINUTE_MODEL,
        task.feeder,
        task.data,
    )


def _consumption_kwh_per_household(year, params: dict[str, Any]) -> float:
    demand = ewh_params_from_fields(params).demand_kwh_per_household_day
    return year.passive_kwh_per_household_year + 365.0 * demand


def run_load_correlation(
    task: Task, client_factory: ClientFactory, v_rise_limit_pu: float = 0.03
) -> dict[str, Any]:
    """Voltage-rise violations with actual load and PV, EWHs on the no-DR schedule, no guard.

    Returns
    -------
    dict
        ``violation_minutes`` (minutes with any node above the limit), ``violation_node_minutes``,
        ``max_voltage_rise_pu``, ``min_transformer_power_kw``, ``kwp_per_household``,
        ``switches_per_ewh_per_day`` of the schedule, ``pv_energy_kwh``, ``days``.
    """
    from plant_sim.grid.powerflow import PowerFlowEngine
    from plant_sim.studies.dachcz import kwp_per_household_at_penetration

    year, feeder = _task_year(task), _feeder(task.feeder)
    params = task.params
    rows, ewh_kw, switches = no_dr_schedule(_schedule_task(task), client_factory, year)
    cons = _consumption_kwh_per_household(year, params)
    kwp_hh = kwp_per_household_at_penetration(float(params["penetration"]), year.capacity_factor, cons)
    kwp_bus = feeder.pv_kwp_per_bus(kwp_hh)
    pv = np.asarray(year.pv_bus_p_kw_per_kwp)[rows]
    day = np.any(pv > 0, axis=1)
    p_kw = (np.asarray(year.p_load_kw)[rows] + ewh_kw)[day] - pv[day] * kwp_bus[None, :]
    q_kvar = (
        np.asarray(year.q_load_kvar)[rows][day]
        - np.asarray(year.pv_bus_q_kvar_per_kwp)[rows][day] * kwp_bus[None, :]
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
        "pv_energy_kwh": float((pv * kwp_bus[None, :]).sum() / 60.0),
        "switches_per_ewh_per_day": switches,
    }


def run_backflow_limit(
    task: Task, client_factory: ClientFactory, v_rise_limit_pu: float = 0.03
) -> dict[str, Any]:
    """The backflow limit for the task's PV minute model and heaters (no-DR schedule, task's days).

    Returns
    -------
    dict
        ``p_min_kw`` [kW], ``n_violating_minutes``, ``n_violating_above``, ``penetrations_pct``,
        ``quantile``, ``p_transformer_min_kw``, and ``p_min_head_kw``: the same derivation per outgoing
        feeder head, in feeder order [kW] (the limits of the ``feeder_heads`` controller mode).
    """
    from plant_sim.grid.network_model import network_from_feeder
    from plant_sim.grid.powerflow import PowerFlowEngine
    from plant_sim.studies.backflow_limit import derive_backflow_limits
    from plant_sim.studies.dachcz import (
        dachcz_hosting_capacity,
        kwp_per_household_at_penetration,
        penetration,
    )
    from plant_sim.studies.feeder_report import limit_penetrations

    year, feeder = _task_year(task), _feeder(task.feeder)
    params = task.params
    rows, ewh_kw, _ = no_dr_schedule(_schedule_task(task), client_factory, year)
    cons = _consumption_kwh_per_household(year, params)
    dachcz = penetration(dachcz_hosting_capacity(feeder).kwp_per_household, year.capacity_factor, cons)
    pens = limit_penetrations(dachcz)
    kwp = [
        feeder.pv_kwp_per_bus(kwp_per_household_at_penetration(p, year.capacity_factor, cons)) for p in pens
    ]
    q = float(params.get("p_min_quantile", 0.0))
    network = network_from_feeder(feeder)
    limit, heads = derive_backflow_limits(
        PowerFlowEngine(feeder),
        np.asarray(year.p_load_kw)[rows] + ewh_kw,
        np.asarray(year.q_load_kvar)[rows],
        np.asarray(year.pv_bus_p_kw_per_kwp)[rows],
        np.asarray(year.pv_bus_q_kvar_per_kwp)[rows],
        kwp,
        network.feeder_of_bus[network.bus_ids != network.slack_bus],
        v_rise_limit_pu,
        quantile=q,
    )
    return {
        "p_min_kw": limit.p_min_kw,
        "n_violating_minutes": limit.n_violating_minutes,
        "n_violating_above": limit.n_violating_above,
        "penetrations_pct": [100.0 * p for p in pens],
        "quantile": q,
        "p_transformer_min_kw": limit.p_transformer_min_kw,
        "p_min_head_kw": [h.p_min_kw for h in heads],
    }


def run_task(task: Task, client_factory: ClientFactory) -> dict[str, Any]:
    """Run ``task`` against controllers opened by ``client_factory`` (e.g.
    :func:`api.inprocess.direct_client`, chosen by the caller) and return its summary; every value is a
    JSON number, string, list or dict."""
    if task.kind == "loop":
        out = run_loop(task, client_factory)
    elif task.kind == "load_correlation":
        out = run_load_correlation(task, client_factory)
    elif task.kind == "backflow_limit":
        out = run_backflow_limit(task, client_factory)
    else:  # pragma: no cover - Task validates its kind
        raise ValueError(task.kind)
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}
