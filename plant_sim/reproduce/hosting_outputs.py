"""The files of ``pvdr hosting-capacity``: ``results.json``, ``registration.json``, ``report.md`` and the
figures, from :func:`plant_sim.studies.hosting_capacity.hosting_capacity_results`."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from plant_sim.reproduce.run import json_safe


def _pct(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(float(x)) else f"{float(x):.2f}"


def write_hosting_outputs(results: dict[str, Any], out: Path) -> dict[str, Path]:
    """``results.json``, ``registration.json``, ``report.md`` and the figures of a hosting-capacity study."""
    from plant_sim.plots.hosting import plot_nodal_capacity, plot_rise_by_bus

    out.mkdir(parents=True, exist_ok=True)
    reg = out / "registration.json"
    reg.write_text(json.dumps(results.pop("registration"), indent=2) + "\n")
    results["registration_file"] = reg.name
    figs = {
        "nodal_hosting_capacity": plot_nodal_capacity(results, out / "nodal_hosting_capacity.png"),
        "rise_by_bus": plot_rise_by_bus(results, out / "rise_by_bus.png"),
    }
    (out / "results.json").write_text(json.dumps(json_safe(results), indent=2) + "\n")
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
        *_backflow_lines(r),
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


def _backflow_lines(r: dict) -> list[str]:
    """Each mode's PV at its DR capacity, the lowest transformer power of its DR run there and the largest
    export without heaters, against the transformer's rating."""
    tb = r.get("transformer_backflow") or {}
    sn = tb.get("sn_kva")
    rows = tb.get("controller_modes") or {}
    if not rows:
        return []

    def one(m: str, v: dict) -> str:
        low = v.get("lowest_transformer_power_kw_at_dr")
        seen = f"lowest transformer power in the DR run {low:,.0f} kW" if low is not None else "no DR run"
        export = v["largest_backflow_kw_at_dr_without_heaters"]
        return f"{m}: {v['pv_kwp_at_dr']:,.0f} kWp, {seen}, export up to {export:,.0f} kW without heaters"

    over = [
        m
        for m, v in rows.items()
        if sn
        and v.get("lowest_transformer_power_kw_at_dr") is not None
        and -v["lowest_transformer_power_kw_at_dr"] > sn
    ]
    note = (
        f" The DR run exceeds the {sn:,.0f} kVA rating in reverse in {', '.join(over)}: the 3 % rise and the "
        "curtailment limit are the criteria, not the transformer's loading (docs/hosting_capacity.md)."
        if over
        else ""
    )
    rating = f" (transformer {sn:,.0f} kVA)" if sn else ""
    head = f"- At each mode's DR capacity{rating}"
    return [f"{head}: {'; '.join(one(m, v) for m, v in rows.items())}.{note}"]
