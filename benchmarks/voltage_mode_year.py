"""Voltage mode on the full year (not a test): one closed-loop year per penetration, the DR criteria judged.

The full reproduction leaves the feeder-aware ``voltage`` mode out by default (its year runs are the slow
ones, docs/reproduction.md "Voltage mode on the full year"); this script measures its full-year DR figures
directly, in the configuration the reproduction gives the mode: perfect forecast, the transformer at its
rating, a LinDistFlow rise row per bus, the voltage guard and the reproduction's work limit of 300
branch-and-bound nodes per HiGHS MIP run. Each penetration P runs as its own process::

    PVDR_SOLVER_MIP_MAX_NODES=300 pvdr simulate --mode perfect --controller-mode voltage \\
        --penetration P --deadline-s 60 --json [--pv-minute-model M]

``--jobs`` of them at a time. It prints one row per penetration (minutes over 3 %, highest rise, PV shed in
kWh and % of the available PV, the split planned / guard, guard heater energy, hot water short, incumbent
answers, fallback and missed hours, wall time) and the three DR criteria of :mod:`plant_sim.reproduce.sweeps`
over the evaluated points: for each, the highest passing penetration below the lowest failing one
(:func:`plant_sim.reproduce.hosting.criterion_bracket`), with any pass above a failure listed.

Usage::

    .venv/bin/python benchmarks/voltage_mode_year.py                       # defaults below; table
    #   --penetrations 30,35,40,45,50,55,60,70,75,76,76.67,80 (in %)  --pv-minute-model wvm  --jobs 2
    #   --curtailment-limit-pct 3  --nodes 300  --json  --out DIR (each run's summary.json kept there)
    #   --start YYYY-MM-DD --days N (a part of the year instead, e.g. to try the script)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import cpu_model, git_commit  # noqa: E402

from plant_sim.inputs.pv_minute import DEFAULT_PV_MINUTE_MODEL, PV_MINUTE_MODELS  # noqa: E402
from plant_sim.reproduce.hosting import criterion_bracket  # noqa: E402
from plant_sim.reproduce.sweeps import DR_CRITERIA, dr_criteria, shed_pct_of_available  # noqa: E402

DEFAULT_PENETRATIONS_PCT = "30,35,40,45,50,55,60,70,75,76,76.67,80"
#: Answer deadline of every controller request [s]: a wall-clock backstop; the solves end by their optimum
#: or the work limit long before it (the slowest whole-day solves take about 15 s here).
DEADLINE_S = 60


class RunFailed(RuntimeError):
    """One ``pvdr simulate`` year failed (its exit code and the tail of its stderr in the message)."""


def run_year(
    penetration_pct: float, pv_minute_model: str, nodes: int, days: list[str] | None = None
) -> dict[str, Any]:
    """One closed-loop year (or ``days`` = ``["--start", D, "--days", N]``) in voltage mode.

    Returns the summary of ``pvdr simulate --json`` plus ``wall_s`` [s]; raises :class:`RunFailed`.
    """
    cmd = [sys.executable, "-m", "pvdr", "simulate", "--mode", "perfect", "--controller-mode", "voltage"]
    cmd += ["--penetration", f"{penetration_pct / 100.0:.8f}", "--deadline-s", str(DEADLINE_S), "--json"]
    cmd += ["--pv-minute-model", pv_minute_model, *(days or [])]
    path = os.pathsep.join(x for x in (str(ROOT), os.environ.get("PYTHONPATH", "")) if x)
    env = {**os.environ, "PVDR_SOLVER_MIP_MAX_NODES": str(nodes), "PYTHONPATH": path}
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall_s = time.perf_counter() - t0
    if out.returncode != 0:
        raise RunFailed(
            f"pvdr simulate at {penetration_pct:g} % failed ({out.returncode}): {out.stderr[-800:]}"
        )
    try:
        summary = json.loads(out.stdout)
    except ValueError as exc:
        raise RunFailed(f"pvdr simulate at {penetration_pct:g} %: no JSON summary on stdout ({exc})") from exc
    summary["wall_s"] = wall_s
    return summary


def row_of(summary: dict[str, Any], curtailment_limit_pct: float) -> dict[str, Any]:
    """The table's row of one year's summary (energies [kWh], rise [p.u.], shares [%], times [s]).

    ``incumbent_answers`` are plans not proven optimal (the solver's incumbent at the work limit or at the
    deadline); ``fallback_hours`` and ``missed_control_hours`` count hours without a solver plan.
    """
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
        "incumbent_answers": int(sources.get("incumbent", 0)),
        "fallback_hours": int(summary.get("fallback_hours", 0)),
        "missed_control_hours": int(summary.get("missed_control_hours", 0)),
        "wall_s": float(summary["wall_s"]),
        "criteria": dr_criteria(summary, curtailment_limit_pct),
    }


def verdicts(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Each DR criterion over the rows: the highest pass below the lowest failure [%], and how it ends.

    ``status`` is ``bracketed`` (a pass below a failure), ``capped`` (nothing failed: the capacity is at
    least the value) or ``below_range`` (the lowest point run failed: the capacity is below it).
    """
    outcomes = {r["penetration_pct"]: r["criteria"] for r in rows}
    out = {}
    for c in DR_CRITERIA:
        b = criterion_bracket(outcomes, c)
        passed_below = b.value > 0.0  # the bracket's floor (0) when no point below the failure passed
        status = "capped" if b.capped else ("bracketed" if passed_below else "below_range")
        out[c] = {
            "hosting_capacity_pct": b.value if passed_below or b.capped else None,
            "lowest_failure_pct": None if b.capped else b.hi,
            "status": status,
            "passes_above_failure_pct": b.passes_above_failure,
        }
    return out


def verdict_text(name: str, v: dict[str, Any]) -> str:
    """One line of the text output for a criterion's verdict."""
    above = (
        f"; passes above the failure: {v['passes_above_failure_pct']} %"
        if v["passes_above_failure_pct"]
        else ""
    )
    if v["status"] == "capped":
        return f"{name}: >= {v['hosting_capacity_pct']:g} % (every point run passed)"
    if v["status"] == "below_range":
        return f"{name}: < {v['lowest_failure_pct']:g} % (the lowest point run failed){above}"
    return f"{name}: {v['hosting_capacity_pct']:g} % (lowest failure {v['lowest_failure_pct']:g} %){above}"


def parse_penetrations(text: str) -> list[float]:
    """``"45,50,..."`` -> sorted distinct penetrations [%]; ``ValueError`` naming the bad entry."""
    out = set()
    for item in text.split(","):
        if not item.strip():
            continue
        try:
            p = float(item)
        except ValueError:
            raise ValueError(f"{item.strip()!r} is not a number") from None
        if not (math.isfinite(p) and p > 0):
            raise ValueError(f"{item.strip()!r} must be a finite penetration above 0 %")
        out.add(round(p, 6))
    if not out:
        raise ValueError("no penetration given")
    return sorted(out)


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
        pens = parse_penetrations(args.penetrations)
    except ValueError as exc:
        ap.error(f"--penetrations: {exc}")
    if args.jobs < 1 or args.nodes < 1 or (args.days is not None and args.days < 1):
        ap.error("--jobs, --nodes and --days must be at least 1")
    if not (math.isfinite(args.curtailment_limit_pct) and args.curtailment_limit_pct >= 0):
        ap.error("--curtailment-limit-pct must be a finite share >= 0")
    days = (["--start", args.start] if args.start else []) + (
        ["--days", str(args.days)] if args.days is not None else []
    )
    t0 = time.perf_counter()
    summaries: dict[float, dict[str, Any]] = {}
    failures: list[str] = []
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = {pool.submit(run_year, p, args.pv_minute_model, args.nodes, days): p for p in pens}
        for fut in as_completed(futures):
            p = futures[fut]
            try:
                s = fut.result()
            except RunFailed as exc:
                failures.append(str(exc))
                print(f"... {exc}", file=sys.stderr, flush=True)
                continue
            summaries[p] = s
            line = (
                f"... {p:g} %: {s['violation_minutes']} minutes over 3 %, {s['energy_shed_kwh']:.1f} kWh shed"
            )
            print(f"{line}, {s['wall_s']:.0f} s", file=sys.stderr, flush=True)
            if args.out is not None:
                args.out.mkdir(parents=True, exist_ok=True)
                (args.out / f"{p!r}.json").write_text(json.dumps(s, indent=1))
    rows = [row_of(summaries[p], args.curtailment_limit_pct) for p in sorted(summaries)]
    res = {
        "rows": rows,
        "criteria": verdicts(rows) if rows else {},
        "failed": failures,
        "meta": {
            "pv_minute_model": args.pv_minute_model,
            "curtailment_limit_pct": args.curtailment_limit_pct,
            "nodes": args.nodes,
            "deadline_s": DEADLINE_S,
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
        return 1 if failures else 0
    span = "full year" if not days else " ".join(days)
    print(
        f"voltage mode, {span}, PV minute model {args.pv_minute_model}, work limit {args.nodes} nodes, "
        f"curtailment limit {args.curtailment_limit_pct:g} %"
    )
    print(
        "| penetration [%] | minutes over 3 % | highest rise [p.u.] | PV shed [kWh] | [% of available] "
        "| planned + guard [kWh] | guard heater energy [kWh] | hot water short [kWh] | incumbent answers "
        "| fallback + missed hours | wall [s] |"
    )
    print("|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['penetration_pct']:.2f} | {r['violation_minutes']} | {r['max_voltage_rise_pu']:.4f} "
            f"| {r['energy_shed_kwh']:,.1f} | {r['shed_pct_of_available']:.2f} "
            f"| {r['energy_shed_planned_kwh']:,.0f} + {r['energy_shed_realtime_kwh']:,.0f} "
            f"| {r['guard_heater_energy_kwh']:,.0f} | {r['unmet_hot_water_kwh']:.1f} "
            f"| {r['incumbent_answers']} of {r['answers']} "
            f"| {r['fallback_hours']} + {r['missed_control_hours']} | {r['wall_s']:.0f} |"
        )
    for c, v in res["criteria"].items():
        print(verdict_text(c, v))
    if any(r["fallback_hours"] or r["missed_control_hours"] for r in rows):
        print(
            "warning: some hours ran without a solver plan (fallback or missed hours); "
            "those years are not comparable"
        )
    for f in failures:
        print(f"failed: {f}")
    m = res["meta"]
    print(f"{m['wall_s']:.0f} s in all, {args.jobs} at a time; commit {m['commit']}, {m['cpu']}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
