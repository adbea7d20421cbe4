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
- :func:`write_hosting_outputs`: ``results.json``, ``report.md`` and the figures.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from plant_sim.grid.feeder import Feeder
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.studies.dachcz import DACHCZ_RISE_LIMIT_PU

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


def registration(year: Any, feeder: Feeder, mode: str, penetration: float, limits: dict[str, Any]) -> dict:
    """The service's registration body (``FeederCreate``, JSON) for ``feeder`` in controller ``mode`` at
    ``penetration`` [-] with the study's ``limits`` (``p_min_kw``, ``p_max_kw``, ``p_min_head_kw``)."""
    from api.inprocess import direct_client
    from plant_sim.loop.closed_loop import ClosedLoop, Scenario

    sc = Scenario(
        mode="mpc",
        penetration=float(penetration),
        p_min_kw=float(limits["p_min_kw"]),
        p_max_kw=float(limits["p_max_kw"]),
        controller_mode=mode,
        p_min_head_kw=tuple(limits.get("p_min_head_kw") or ()),
        feeder_id=feeder_id_of(feeder.name),
    )
    with direct_client() as client:
        cfg = ClosedLoop(year, feeder, sc, client).feeder_config()
    return json.loads(cfg.model_dump_json())


def _pct(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(float(x)) else f"{float(x):.2f}"


def write_hosting_outputs(results: dict[str, Any], out: Path) -> dict[str, Path]:
    """``results.json``, ``registration.json``, ``report.md`` and the figures of a hosting-capacity study."""
    from plant_sim.plots.hosting import plot_nodal_capacity, plot_rise_by_bus
    from plant_sim.reproduce.run import _json_safe

    out.mkdir(parents=True, exist_ok=True)
    reg = out / "registration.json"
    reg.write_text(json.dumps(results.pop("registration"), indent=2) + "\n")
    results["registration_file"] = reg.name
    figs = {
        "nodal_hosting_capacity": plot_nodal_capacity(results, out / "nodal_hosting_capacity.png"),
        "rise_by_bus": plot_rise_by_bus(results, out / "rise_by_bus.png"),
    }
    (out / "results.json").write_text(json.dumps(_json_safe(results), indent=2) + "\n")
    report = out / "report.md"
    report.write_text(_report(results, figs))
    return {"results": out / "results.json", "report": report, "registration": reg, **figs}


def _report(r: dict[str, Any], figs: dict[str, Path]) -> str:
    inp = r["inputs"]
    lines = [
        f"# Hosting capacity: {inp['feeder']}",
        "",
        f"{inp['buses']} injection buses, {inp['households']} households, {inp['heaters']} heaters, "
        f"{inp['feeder_heads']} outgoing feeders; transformer limit {r['limits']['p_max_kw']:.0f} kW. "
        f"Data: {inp['data']}; {inp['days_kept']} days kept, {len(inp['days_dropped'])} dropped; "
        f"searches on {inp['search_days']} days ({r['variant']} variant). PV minute model "
        f"{r['pv_minute_model']}; curtailment limit {r['curtailment_limit_pct']:g} % of the available PV.",
        "",
        "## Table I per controller mode",
        "",
        "| controller mode | DACHCZ [%] | load correlation [%] | **DR** [%] | DR, voltage only [%] "
        "| DR without curtailment [%] | shed at DR [% of available] | shed at 70 % [kWh] "
        "| minutes over 3 % at DR + 5 points |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for mode, e in r["controller_modes"].items():
        hc = e["hosting_capacity_pct"]
        best = " (best)" if mode == r["best_controller_mode"] else ""
        lines.append(
            f"| {mode}{best} | {_pct(hc.get('dachcz'))} | {_pct(hc.get('load_correlation'))} "
            f"| **{_pct(hc.get('dr'))}** | {_pct(hc.get('dr_voltage_only'))} "
            f"| {_pct(hc.get('dr_without_curtailment'))} | {_pct(e.get('dr_shed_pct_at_hosting_capacity'))} "
            f"| {e.get('energy_shed_kwh_at_70_pct', float('nan')):,.0f} "
            f"| {e.get('minutes_over_limit_5_points_above_hosting_capacity', '-')} |"
        )
    lim = r["limits"]
    heads = ", ".join(f"bus {b}: {v:.0f} kW" for b, v in lim["p_min_head_kw"].items())
    lines += [
        "",
        "## Limits to configure",
        "",
        f"- transformer backflow limit `p_min_kw` (the paper's mode): **{lim['p_min_kw']:.0f} kW** "
        "(derived: the lowest transformer power of a minute over 3 %, heaters on the no-DR schedule)",
        f"- per feeder head (controller mode `feeder_heads`): {heads}",
        f"- transformer import limit `p_max_kw`: {lim['p_max_kw']:.0f} kW",
        f"- registration for the service (best mode `{r['best_controller_mode']}` at its DR hosting "
        f"capacity): [`{r['registration_file']}`]({r['registration_file']}), the body of `POST /v1/feeders`",
        "",
        "## Where the 3 % rise binds",
        "",
        f"![rise by bus]({figs['rise_by_bus'].name})",
        "",
        "The rise of every bus over the busbar in the DACHCZ worst case (no load, all PV at rated power) "
        "against penetration; the buses are in feeder order.",
        "",
        "## Nodal hosting capacity",
        "",
        f"![nodal hosting capacity]({figs['nodal_hosting_capacity'].name})",
        "",
        "The PV each bus can take alone (no load, nothing elsewhere) before some bus rises 3 %: "
        f"lowest {min(r['nodal_hosting_capacity_kwp'].values()):.1f} kWp, highest "
        f"{max(r['nodal_hosting_capacity_kwp'].values()):.1f} kWp.",
        "",
    ]
    return "\n".join(lines)


def hosting_capacity_results(table1: dict[str, Any], feeder: Feeder, year: Any) -> dict[str, Any]:
    """The results of ``pvdr hosting-capacity`` from the Table I study ``table1`` (the pipeline's results
    with ``table1_only``) on ``feeder`` with the mapped ``year``: limits, nodal capacity, the rise by bus
    and penetration, the inputs read and the registration body (popped into its own file on writing)."""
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
        "registration": registration(year, feeder, best, p_dr, mode_limits),
    }
