"""Benchmark (not a test): solve time with grid limit rows against the same problems without them.

Problems: full days (144 steps from 00:00) of the reference system of ``benchmarks/mpc_year.py`` (its data
and :func:`~benchmarks.mpc_year.day_problem`: 20 individually controlled 4.5 kW EWHs, P_max = 220 kW,
P_min = -150 kW, c_sw = 0.1 EUR), with either 20 individually controlled PV groups (ramp) or one PV group
of all 20 units (ramp, ``--pv-groups 1``). Each problem is solved in three variants:

* ``none``: no grid rows (eq. (1)-(7) alone);
* ``heads``: two feeder-head rows in kW, buses 0-9 and 10-19 (ten EWH groups each; their PV, or half of
  the single PV group), each with half the passive load as constant and limits ``p_min / 2 .. p_max / 2``;
* ``voltage``: one voltage-rise row per bus (20 rows) in p.u. from a radial feeder: the sensitivity of bus
  ``i`` to power at bus ``j`` is ``R_PU_PER_KW * (min(i, j) + 1)`` times a seeded factor in [0.8, 1.2]
  (PV raises, EWH and passive load lower the voltage; the load is shared evenly over the buses), limit
  ``V_RISE_MAX_PU``, soft with :data:`V_PENALTY_EUR_PER_PU_H`.

Every variant is solved by each route in ``--routes``; wall-clock and CPU time per solve are recorded and
summarised as median / p99 per route and variant, with the ratio to ``none``, the statuses, the share
answered by the separable DP and the largest proven gap. The objectives of the routes
are compared per problem (max relative difference, only where both proved optimality).

    python benchmarks/grid_rows.py --json [--days 6] [--pv-groups 20 1] [--routes fast highs pyomo]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.mpc_year import N_BUS, day_problem, load_year
from controller.problem import ControlProblem, GridLimitRow, PvControl, PvGroup, SolverOptions
from controller.result import SolveResult
from controller.solve import solve

#: Voltage sensitivity per section of the radial feeder [p.u./kW] (bus i to bus j: (min(i, j) + 1) sections).
R_PU_PER_KW = 1.6e-5
#: Voltage-rise limit of every bus row [p.u.] (limit minus margin, relative to the transformer set point).
V_RISE_MAX_PU = 0.02
#: Penalty of a voltage-row violation [EUR per p.u. and hour].
V_PENALTY_EUR_PER_PU_H = 1e5
VARIANTS = ("none", "heads", "voltage")


def with_pv_groups(p: ControlProblem, n_groups: int) -> ControlProblem:
    """The problem with its 20 PV units in 20 groups (as built) or summed into one ramp group."""
    if n_groups == len(p.pv_groups):
        return p
    f = np.sum([g.p_forecast_kw for g in p.pv_groups], axis=0)
    one = PvGroup(sum(g.p_rated_kw for g in p.pv_groups), f, PvControl.RAMP, tuple(range(N_BUS)))
    return dataclasses.replace(p, pv_groups=(one,))


def pv_bus_share(p: ControlProblem) -> np.ndarray:
    """(S, 20) share of each PV group at each bus [-]: identity, or 1/20 for the single group."""
    if len(p.pv_groups) == N_BUS:
        return np.eye(N_BUS)
    return np.full((1, N_BUS), 1.0 / N_BUS)


def head_rows(p: ControlProblem) -> tuple[GridLimitRow, ...]:
    """Two feeder-head rows [kW]: buses 0-9 and 10-19."""
    share = pv_bus_share(p)
    rows = []
    for f, buses in enumerate((np.arange(10), np.arange(10, 20))):
        on_feeder = np.isin(np.arange(N_BUS), buses).astype(float)
        rows.append(
            GridLimitRow(
                name=f"feeder {f + 1} head",
                constant=0.5 * np.asarray(p.p_load_kw, dtype=float),
                coef_ewh_per_kw=on_feeder,
                coef_pv_per_kw=-(share @ on_feeder),
                lower=p.p_min_kw / 2,
                upper=p.p_max_kw / 2,
            )
        )
    return tuple(rows)


def voltage_rows(p: ControlProblem, rng: np.random.Generator) -> tuple[GridLimitRow, ...]:
    """One voltage-rise row per bus [p.u.] of a radial feeder (see the module docstring)."""
    idx = np.arange(N_BUS)
    sens = R_PU_PER_KW * (np.minimum(idx[:, None], idx[None, :]) + 1) * rng.uniform(0.8, 1.2, (N_BUS, N_BUS))
    load_bus = np.asarray(p.p_load_kw, dtype=float)[None, :] / N_BUS  # (1, N) per bus [kW]
    share = pv_bus_share(p)
    return tuple(
        GridLimitRow(
            name=f"bus {i + 1} voltage",
            constant=-(sens[i].sum() * load_bus[0]),
            coef_ewh_per_kw=-sens[i],
            coef_pv_per_kw=share @ sens[i],
            upper=V_RISE_MAX_PU,
            penalty_eur_per_unit_h=V_PENALTY_EUR_PER_PU_H,
        )
        for i in range(N_BUS)
    )


def summary(t: list[float]) -> dict[str, float]:
    a = np.asarray(t) * 1000.0
    return {"p50_ms": round(float(np.median(a)), 2), "p99_ms": round(float(np.percentile(a, 99)), 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--days", type=int, default=6, help="days spread evenly over the year")
    ap.add_argument("--pv-groups", type=int, nargs="+", default=[20, 1], choices=[1, 20])
    ap.add_argument("--routes", nargs="+", default=["fast", "highs", "pyomo"])
    ap.add_argument("--penetration", type=float, default=0.7)
    ap.add_argument("--c-sw", type=float, default=0.1)
    ap.add_argument("--p-min", type=float, default=-150.0)
    ap.add_argument("--time-limit", type=float, default=30.0, help="time limit per solve [s]")
    ap.add_argument("--gap", type=float, default=1e-4, help="relative MIP gap")
    args = ap.parse_args()

    data = load_year()
    n_days = np.asarray(data["load"]).shape[0]
    days = np.unique(np.linspace(0, n_days - 1, args.days + 2).round().astype(int))[1:-1]
    rng = np.random.default_rng(42)
    wall: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    status: dict[str, dict[str, int]] = {}
    dp_share: dict[str, list[bool]] = {}
    gaps: dict[str, list[float]] = {}
    rel_diff: dict[str, float] = {}
    binding: dict[str, int] = {}
    opts = {
        r: SolverOptions(route=r, time_limit_s=args.time_limit, mip_rel_gap=args.gap) for r in args.routes
    }
    for n_pv in args.pv_groups:
        for d in days:
            soc = rng.uniform(0.3, 0.9, N_BUS) * float(data["draw_kwh_day"])  # type: ignore[arg-type]
            base = with_pv_groups(day_problem(data, int(d), soc, np.zeros(N_BUS, dtype=bool), args), n_pv)
            probs = {
                "none": base,
                "heads": dataclasses.replace(base, grid_rows=head_rows(base)),
                "voltage": dataclasses.replace(base, grid_rows=voltage_rows(base, rng)),
            }
            totals: dict[str, dict[str, float]] = {}
            for variant, p in probs.items():
                for route in args.routes:
                    key = f"pv{n_pv}/{variant}/{route}"
                    t, c = time.perf_counter(), time.process_time()
                    r: SolveResult = solve(p, opts[route])
                    wall.setdefault(key, []).append(time.perf_counter() - t)
                    cpu.setdefault(key, []).append(time.process_time() - c)
                    st = status.setdefault(key, {})
                    st[r.status.value] = st.get(r.status.value, 0) + 1
                    dp_share.setdefault(key, []).append(r.termination.startswith("dp"))
                    gaps.setdefault(key, []).append(float(r.mip_gap))
                    if r.status.value == "optimal":
                        totals.setdefault(variant, {})[route] = r.objective_eur + r.slack_penalty_eur
            for variant, by_route in totals.items():
                vals = list(by_route.values())
                if len(vals) > 1:
                    k = f"pv{n_pv}/{variant}"
                    diff = (max(vals) - min(vals)) / max(abs(min(vals)), 1e-9)
                    rel_diff[k] = max(rel_diff.get(k, 0.0), diff)
            ref = {v: next(iter(totals[v].values())) for v in totals}
            for variant in ("heads", "voltage"):
                if variant in ref and "none" in ref and ref[variant] > ref["none"] * (1 + 1e-6) + 1e-9:
                    k = f"pv{n_pv}/{variant}"
                    binding[k] = binding.get(k, 0) + 1
    table = {}
    for key in wall:
        n_pv, variant, route = key.split("/")
        ref_key = f"{n_pv}/none/{route}"
        w, c = summary(wall[key]), summary(cpu[key])
        wr, cr = summary(wall[ref_key]), summary(cpu[ref_key])
        table[key] = {
            "wall": w,
            "cpu": c,
            "ratio_wall_p50": round(w["p50_ms"] / max(wr["p50_ms"], 1e-9), 2),
            "ratio_wall_p99": round(w["p99_ms"] / max(wr["p99_ms"], 1e-9), 2),
            "ratio_cpu_p50": round(c["p50_ms"] / max(cr["p50_ms"], 1e-9), 2),
            "ratio_cpu_p99": round(c["p99_ms"] / max(cr["p99_ms"], 1e-9), 2),
            "statuses": status[key],
            "share_dp": round(float(np.mean(dp_share[key])), 3),
            "max_gap": float(np.max(gaps[key])),
        }
    out = {
        "inputs": data["inputs"],
        "days": [int(d) for d in days],
        "problems_per_cell": len(days),
        "table": table,
        "objective_max_rel_diff_between_routes": rel_diff,
        "rows_raise_the_optimum_on": binding,
        "params": {
            "penetration": args.penetration,
            "c_sw_eur": args.c_sw,
            "p_min_kw": args.p_min,
            "time_limit_s": args.time_limit,
            "mip_rel_gap": args.gap,
            "r_pu_per_kw": R_PU_PER_KW,
            "v_rise_max_pu": V_RISE_MAX_PU,
        },
    }
    if args.json:
        print(json.dumps(out))
    else:
        for key, row in table.items():
            print(f"{key:24s} {row}")
        print({k: v for k, v in out.items() if k != "table"})


if __name__ == "__main__":
    main()
