"""Voltage mode on the full year (not a test): one closed-loop year per penetration, the DR criteria judged.

The full reproduction leaves the feeder-aware ``voltage`` mode out by default (its year runs are the slow
ones, docs/reproduction.md "Voltage mode on the full year"); this script measures its full-year DR figures
directly, in the configuration the reproduction gives the mode: perfect forecast, the transformer at its
rating, a LinDistFlow rise row per bus, the voltage guard and the reproduction's work limit of 300
branch-and-bound nodes per HiGHS MIP run. Each penetration P runs as its own process::

    PVDR_SOLVER_MIP_MAX_NODES=300 pvdr simulate --mode perfect --controller-mode voltage \\
        --penetration P --deadline-s 60 --json [--pv-minute-model M]

``--jobs`` of them at a time. It prints one row per penetration (minutes over 3 %, highest rise, PV shed in
kWh and % of the available PV, the split planned / guard, guard heater energy, work-limited answers, wall
time) and the three DR criteria of :mod:`plant_sim.reproduce.sweeps` over the evaluated points: for each,
the highest passing penetration below the lowest failing one (:func:`plant_sim.reproduce.hosting.
criterion_bracket`), with any pass above a failure listed.

Usage::

    .venv/bin/python benchmarks/voltage_mode_year.py                       # defaults below; table
    #   --penetrations 45,50,60,70,75,76.67,80 (in %)  --pv-minute-model wvm  --jobs 2
    #   --curtailment-limit-pct 3  --nodes 300  --json  --out DIR (each run's summary.json kept there)
    #   --start YYYY-MM-DD --days N (a part of the year instead, e.g. to try the script)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import cpu_model, git_commit  # noqa: E402

from plant_sim.inputs.pv_minute import DEFAULT_PV_MINUTE_MODEL, PV_MINUTE_MODELS  # noqa: E402
from plant_sim.reproduce.hosting import criterion_bracket  # noqa: E402
from plant_sim.reproduce.sweeps import DR_CRITERIA, dr_criteria, shed_pct_of_available  # noqa: E402

DEFAULT_PENETRATIONS_PCT = "45,50,60,70,75,76.67,80"


def run_year(
    penetration_pct: float, pv_minute_model: str, nodes: int, days: list[str] | None = None
) -> dict[str, Any]:
    """One closed-loop year (or ``days`` = ``["--start", D, "--days", N]``) in voltage mode.

    Returns the summary of ``pvdr simulate --json`` plus ``wall_s`` [s].
    """
    cmd = [sys.executable, "-m", "pvdr", "simulate", "--mode", "perfect", "--controller-mode", "voltage"]
    cmd += ["--penetration", f"{penetration_pct / 100.0:.6f}", "--deadline-s", "60", "--json"]
    cmd += ["--pv-minute-model", pv_minute_model, *(days or [])]
    env = {**os.environ, "PVDR_SOLVER_MIP_MAX_NODES": str(nodes), "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall_s = time.perf_counter() - t0
    if out.returncode != 0:
        tail = out.stderr[-800:]
        raise SystemExit(f"pvdr simulate at {penetration_pct:g} % failed ({out.returncode}): {tail}")
    summary = json.loads(out.stdout)
    summary["wall_s"] = wall_s
    return summary


def row_of(summary: dict[str, Any], curtailment_limit_pct: float) -> dict[str, Any]:
    """The table's row of one year's summary (energies [kWh], rise [p.u.], shares [%], times [s])."""
    sources = summary.get("decision_sources", {})
    return {
        "penetration_pct": round(float(summary["penetration_pct"]), 6),
        "violation_minutes": int(summary["violation_minutes"]),
        "max_voltage_rise_pu": float(summary["max_voltage_rise_pu"]),
        "energy_shed_kwh": float(summary["energy_shed_kwh"]),
        "shed_pct_of_available": shed_pct_of_available(summary),
        "energy_shed_planned_kwh": float(summary["energy_shed_planned_kwh"]),
        "energy_shed_realtime_kwh": float(summary["energy_shed_realtime_kwh"]),
        "guard_heater_energy_kwh": float(summary["guard_heater_energy_kwh"]),
        "unmet_hot_water_kwh": float(summary["unmet_hot_water_kwh"]),
        "answers": int(sum(sources.values())),
        "work_limited_answers": int(sources.get("incumbent", 0)),
        "wall_s": float(summary["wall_s"]),
        "criteria": dr_criteria(summary, curtailment_limit_pct),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--penetrations", default=DEFAULT_PENETRATIONS_PCT, help="comma-separated, in %%")
    ap.add_argument("--pv-minute-model", default=DEFAULT_PV_MINUTE_MODEL, choices=list(PV_MINUTE_MODELS))
    ap.add_argument("--jobs", type=int, default=2, help="years run at a time")
    ap.add_argument("--curtailment-limit-pct", type=float, default=3.0)
    ap.add_argument("--nodes", type=int, default=300, help="work limit [branch-and-bound nodes per MIP run]")
    ap.add_argument("--start", default=None, help="first day (YYYY-MM-DD; default: the year's first)")
    ap.add_argument("--days", type=int, default=None, help="number of days (default: the whole year)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--out", type=Path, default=None, help="keep each run's summary as DIR/P.json")
    args = ap.parse_args(argv)
    try:
        pens = sorted({round(float(x), 6) for x in args.penetrations.split(",") if x.strip()})
    except ValueError:
        print(f"error: --penetrations: not a comma-separated list of numbers: {args.penetrations!r}")
        return 2
    if not pens or min(pens) <= 0 or args.jobs < 1 or args.nodes < 1:
        print("error: need penetrations > 0 %, --jobs >= 1 and --nodes >= 1")
        return 2
    days = (["--start", args.start] if args.start else []) + (["--days", str(args.days)] if args.days else [])
    t0 = time.perf_counter()

    def one(p: float) -> dict[str, Any]:
        s = run_year(p, args.pv_minute_model, args.nodes, days)
        print(f"... {p:g} %: {s['violation_minutes']} minutes over 3 %, {s['energy_shed_kwh']:.0f} kWh shed, "
              f"{s['wall_s']:.0f} s", file=sys.stderr, flush=True)  # fmt: skip
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / f"{p:g}.json").write_text(json.dumps(s, indent=1))
        return s

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        summaries = list(pool.map(one, pens))
    rows = [row_of(s, args.curtailment_limit_pct) for s in summaries]
    outcomes = {r["penetration_pct"]: r["criteria"] for r in rows}
    brackets = {}
    for c in DR_CRITERIA:
        b = criterion_bracket(outcomes, c)
        brackets[c] = {
            "hosting_capacity_pct": b.value,
            "lowest_failure_pct": b.hi if b.hi != float("inf") else None,
            "passes_above_failure_pct": b.passes_above_failure,
        }
    res = {
        "rows": rows,
        "criteria": brackets,
        "meta": {
            "pv_minute_model": args.pv_minute_model,
            "curtailment_limit_pct": args.curtailment_limit_pct,
            "nodes": args.nodes,
            "jobs": args.jobs,
            "start": args.start,
            "days": args.days,
            "wall_s": time.perf_counter() - t0,
            "commit": git_commit(),
            "cpu": cpu_model(),
        },
    }
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    span = "full year" if not days else " ".join(days)
    print(f"voltage mode, {span}, PV minute model {args.pv_minute_model}, work limit {args.nodes} nodes")
    print(
        "| penetration [%] | minutes over 3 % | highest rise [p.u.] | PV shed [kWh] | [% of available] "
        "| planned + guard [kWh] | guard heater energy [kWh] | work-limited answers | wall [s] |"
    )
    print("|---:|---:|---:|---:|---:|---|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['penetration_pct']:.2f} | {r['violation_minutes']} | {r['max_voltage_rise_pu']:.4f} "
            f"| {r['energy_shed_kwh']:,.1f} | {r['shed_pct_of_available']:.2f} "
            f"| {r['energy_shed_planned_kwh']:,.0f} + {r['energy_shed_realtime_kwh']:,.0f} "
            f"| {r['guard_heater_energy_kwh']:,.0f} | {r['work_limited_answers']} of {r['answers']} "
            f"| {r['wall_s']:.0f} |"
        )
    for c, b in brackets.items():
        lo_fail = b["lowest_failure_pct"]
        hi = "no failure" if lo_fail is None else f"lowest failure {lo_fail:g} %"
        above = f", passes above it: {b['passes_above_failure_pct']}" if b["passes_above_failure_pct"] else ""
        print(f"{c}: {b['hosting_capacity_pct']:g} % ({hi}{above})")
    m = res["meta"]
    print(f"{m['wall_s']:.0f} s in all, {args.jobs} at a time; commit {m['commit']}, {m['cpu']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
