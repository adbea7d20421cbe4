"""Hosting capacity of any feeder: what ``pvdr hosting-capacity`` adds to the Table I searches.

The searches themselves (DACHCZ, load correlation, the three DR numbers per controller mode) are the
reproduction's (:func:`plant_sim.reproduce.pipeline.reproduce` with ``table1_only``, on the feeder given);
this module adds what a DSO needs beside them:

- :func:`nodal_hosting_capacity_kwp`: the PV each bus can take alone (no load, its PV at rated power,
  every other bus without PV) before some bus rises 3 % above the busbar;
- :func:`rise_by_bus`: the rise of every bus in the DACHCZ worst case (no load, all PV at rated power) at
  given penetrations, the bus x penetration view of where the 3 % binds;
- :func:`registration`: the controller configuration the service takes to register the feeder with its
  limits (``POST /v1/feeders``), in the best controller mode at its DR hosting capacity;
- :func:`hosting_capacity_results`: all of it beside the Table I results
  (:mod:`plant_sim.reproduce.hosting_outputs` writes the files).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from plant_sim.grid.feeder import Feeder
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.studies.dachcz import DACHCZ_RISE_LIMIT_PU

if TYPE_CHECKING:
    from api.client import ClientFactory

#: Bisection steps of the nodal capacity (the bracket halves each step: 2**-40 of the upper end) [-].
NODAL_STEPS = 40


def _rise(engine: PowerFlowEngine, feeder: Feeder, p_kw: np.ndarray) -> np.ndarray:
    """Highest rise over the busbar per row of injections ``p_kw`` (R, n_load_bus), load convention [p.u.]."""
    res = engine.run(p_kw, np.zeros_like(p_kw), keep_v=True)
    return np.asarray(res.v_pu, dtype=float).max(axis=1) - feeder.v_slack_pu


def nodal_hosting_capacity_kwp(
    feeder: Feeder, rise_limit_pu: float = DACHCZ_RISE_LIMIT_PU, kwp_max: float = 5000.0
) -> np.ndarray:
    """PV each injection bus can take alone before any bus rises ``rise_limit_pu`` over the busbar [kWp].

    No load anywhere, PV at rated power and cos phi = 1 at the one bus, nothing elsewhere; found by
    bisection on the kWp of all buses at once (one power-flow row per bus). A bus whose rise stays below
    the limit up to ``kwp_max`` gets ``kwp_max``.

    Returns
    -------
    numpy.ndarray
        Shape (n_load_bus,), in the order of ``feeder.load_bus_ids`` [kWp].
    """
    engine = PowerFlowEngine(feeder)
    n = feeder.n_load_bus
    eye = np.eye(n)
    lo, hi = np.zeros(n), np.full(n, float(kwp_max))
    capped = _rise(engine, feeder, -eye * hi[:, None]) <= rise_limit_pu
    for _ in range(NODAL_STEPS):
        mid = 0.5 * (lo + hi)
        ok = _rise(engine, feeder, -eye * mid[:, None]) <= rise_limit_pu
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return np.where(capped, float(kwp_max), lo)


def rise_by_bus(feeder: Feeder, kwp_per_household: Sequence[float]) -> np.ndarray:
    """Rise of every injection bus over the busbar in the DACHCZ worst case (no load, all PV at rated
    power, spread as :meth:`~plant_sim.grid.feeder.Feeder.pv_kwp_per_bus` spreads it), one row per value
    of ``kwp_per_household`` [kWp per household] -> shape (len, n_load_bus) [p.u.]."""
    engine = PowerFlowEngine(feeder)
    p = -np.array([feeder.pv_kwp_per_bus(float(k)) for k in kwp_per_household]).reshape(-1, feeder.n_load_bus)
    res = engine.run(p, np.zeros_like(p), keep_v=True)
    return np.asarray(res.v_pu, dtype=float) - feeder.v_slack_pu


def feeder_id_of(name: str) -> str:
    """A feeder id the service accepts (letters, digits, ``_.-``, at most 64, starting alphanumeric) from a
    feeder's name: every other run of characters becomes ``-``."""
    ident = re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-_.")[:64]
    return ident if ident else "feeder"


def registration(
    year: Any,
    feeder: Feeder,
    mode: str,
    penetration: float,
    limits: dict[str, Any],
    client_factory: ClientFactory,
    closed_loop: dict[str, Any] | None = None,
) -> dict:
    """The service's registration body (``FeederCreate``, JSON) for ``feeder`` in controller ``mode`` at
    ``penetration`` [-] with the study's ``limits`` (``p_min_kw``, ``p_max_kw``, ``p_min_head_kw``) and its
    ``closed_loop`` settings (groups, heater size: :data:`plant_sim.reproduce.pipeline.CLOSED_LOOP_FIELDS`);
    the closed loop that builds it is opened on a controller of ``client_factory`` but asks it nothing."""
    from plant_sim.devices.ewh import ewh_params_from_fields
    from plant_sim.loop.closed_loop import ClosedLoop, Scenario

    cl = dict(closed_loop or {})
    ewh = ewh_params_from_fields(cl)

    sc = Scenario(
        mode="mpc",
        penetration=float(penetration),
        p_min_kw=float(limits["p_min_kw"]),
        p_max_kw=float(limits["p_max_kw"]),
        controller_mode=mode,
        p_min_head_kw=tuple(limits.get("p_min_head_kw") or ()),
        feeder_id=feeder_id_of(feeder.name),
        ewh=ewh,
        **{k: cl[k] for k in ("n_ewh_groups", "n_pv_groups", "c_sw_eur") if k in cl},
    )
    with client_factory() as client:
        cfg = ClosedLoop(year, feeder, sc, client).feeder_config()
    return json.loads(cfg.model_dump_json())


def largest_backflow_kw(year: Any, feeder: Feeder, kwp_per_household: float) -> float:
    """The largest export of the feeder's buses over ``year`` at ``kwp_per_household`` of PV, heaters off
    and losses left out: sum over buses of PV minus passive load at its highest [kW] (0 if it never exports).

    An upper bound of what the transformer carries backwards at that penetration without DR (heaters only
    add load), set against its rating by the report.
    """
    kwp_bus = feeder.pv_kwp_per_bus(kwp_per_household)
    export = np.asarray(year.pv_bus_p_kw_per_kwp) @ kwp_bus - np.asarray(year.p_load_kw).sum(axis=1)
    return max(0.0, float(export.max()))


def _lowest_transformer_power_at_dr(entry: dict[str, Any]) -> float | None:
    """The lowest transformer power [kW] of a mode's DR run at its DR hosting capacity (closed loop with the
    controller and the guard), ``None`` if the search has no run there (a capacity below its first point)."""
    dr = float(entry["hosting_capacity_pct"]["dr"])
    for row in entry.get("hosting_search", {}).get("runs", []):
        if abs(float(row["penetration_pct"]) - dr) < 1e-6 and "min_transformer_power_kw" in row:
            return float(row["min_transformer_power_kw"])
    return None


def hosting_capacity_results(
    table1: dict[str, Any], feeder: Feeder, year: Any, client_factory: ClientFactory
) -> dict[str, Any]:
    """The results of ``pvdr hosting-capacity`` from the Table I study ``table1`` (the pipeline's results
    with ``table1_only``) on ``feeder`` with the mapped ``year``: limits, nodal capacity, the rise by bus
    and penetration, the inputs read and the registration body (popped into its own file on writing;
    ``client_factory`` as in :func:`registration`)."""
    from plant_sim.loop.registration import head_buses
    from plant_sim.studies.dachcz import kwp_per_household_at_penetration

    modes = table1["controller_modes"]
    p_max_kw = float(table1["settings"]["p_max_kw"])
    heads = head_buses(feeder)
    head_limits = (modes.get("feeder_heads", {}).get("p_min_kw", {}).get("controller_mode_limits") or {}).get(
        "p_min_head_kw"
    )
    limits = {
        "p_min_kw": float(table1["settings"]["p_min_kw"]),
        "p_max_kw": p_max_kw,
        "p_min_head_kw": {str(b): float(v) for b, v in zip(heads, head_limits or (), strict=False)},
    }
    best = table1["best_controller_mode"]
    p_dr = float(modes[best]["hosting_capacity_pct"]["dr"]) / 100.0
    mode_limits = {
        "p_min_kw": limits["p_min_kw"] if best == "transformer" else -p_max_kw,
        "p_max_kw": p_max_kw,
        "p_min_head_kw": tuple(head_limits or ()),
    }
    cf = float(table1["data"]["pv_capacity_factor"])
    cons = float(table1["data"]["consumption_kwh_per_household_year"])
    hi = float(table1["settings"]["variant"]["search_hi_pct"])
    pens = np.linspace(0.0, hi, 21)
    kwp_hh = [kwp_per_household_at_penetration(p / 100.0, cf, cons) for p in pens]
    rise = rise_by_bus(feeder, kwp_hh)
    nodal = nodal_hosting_capacity_kwp(feeder)
    backflow = {}
    for mode, e in modes.items():
        kwp = kwp_per_household_at_penetration(float(e["hosting_capacity_pct"]["dr"]) / 100.0, cf, cons)
        backflow[mode] = {
            "pv_kwp_at_dr": float(kwp * feeder.households.sum()),
            "largest_backflow_kw_at_dr_without_heaters": largest_backflow_kw(year, feeder, kwp),
            "lowest_transformer_power_kw_at_dr": _lowest_transformer_power_at_dr(e),
        }
    tr = feeder.meta.get("transformer") or {}
    gaps = year.gap_report
    inputs = {
        "feeder": feeder.name,
        "feeder_file": table1["settings"].get("feeder_file"),
        "buses": int(feeder.n_load_bus),
        "households": int(feeder.households.sum()),
        "heaters": int(feeder.has_ewh.sum()),
        "feeder_heads": len(heads),
        "transformer": feeder.meta.get("transformer"),
        "data": year.source,
        "user_files": table1["settings"].get("user_files"),
        "days_kept": int(year.n_days),
        "days_dropped": [{"date": str(d.date), "reasons": list(d.reasons)} for d in gaps.dropped_days],
        "search_days": int(table1["settings"]["search_days_simulated"]),
    }
    return table1 | {
        "limits": limits,
        "nodal_hosting_capacity_kwp": {
            str(int(b)): float(x) for b, x in zip(feeder.load_bus_ids, nodal, strict=True)
        },
        "rise_by_bus": {
            "penetration_pct": [float(p) for p in pens],
            "bus_ids": [int(b) for b in feeder.load_bus_ids],
            "rise_pu": rise.tolist(),
        },
        "inputs": inputs,
        "transformer_backflow": {"sn_kva": tr.get("sn_kva"), "controller_modes": backflow},
        "registration": registration(
            year, feeder, best, p_dr, mode_limits, client_factory, table1["settings"].get("closed_loop")
        ),
    }
