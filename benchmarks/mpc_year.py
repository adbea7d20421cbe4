"""Benchmark (not a test): hourly MPC over the reference year with the fast route, against plain HiGHS.

Scenario (the paper's reference system): 20 buses, one 4.5 kW EWH per bus (individually controlled),
capacity 24 h of the bus's average hot-water demand (10 households x 1.03 kWh = 10.3 kWh), initial SoC
seeded uniform in [30 %, 90 %] of capacity on the first day and then carried over (the plan itself is the
plant: the SoC evolves as planned); 20 individually controlled (ramp) PV units with
``penetration * 2607 kWh * 10 / (8760 h * 0.0983)`` kWp per bus; P_max = 220 kW, P_min = -150 kW
(parameter); c_shed = 0.342 EUR/kWh; c_sw = 0.1 EUR. Forecasts are the actual data (the benchmark times
the solver, not the forecast).
Data: ``plant_sim.inputs.reference_data.load_reference_year()`` averaged from minutes to 10-minute steps;
if that cannot be loaded, a documented synthetic year (clear-sky PV with seeded cloudiness, double-peaked
load, daily price cycle) is used and ``inputs`` says so.

Every MPC re-solve (24 a day, horizon to midnight) is timed. A sample of the same problems (every
``--naive-every``-th) is solved again by the plain bulk-HiGHS route to compare time and objective.

``--controller-mode`` adds the grid rows of a controller mode (docs/controller.md, "Controller modes"),
built exactly as the service builds them (:func:`api.convert.grid_rows.grid_rows`) for the reference feeder
(``plant_sim.grid.feeder_io.load_reference_feeder``) as the plant registers it
(:mod:`plant_sim.loop.registration`: ``network_config`` with each bus's mean passive load, ``group_buses``,
``feeder_head_limits``): EWH and PV unit ``i`` sit at the feeder's ``i``-th injection bus. ``transformer``
has no rows; ``feeder_heads`` one row per outgoing feeder, ``p_min`` of each head ``--p-min-head`` (default
half of ``--p-min`` each), ``p_max`` 220 kW each; ``voltage`` one voltage-rise row per bus, limit
``--v-rise-limit`` minus ``--v-margin``. The transformer keeps eq. (1) with ``--p-min`` in every mode.

    python benchmarks/mpc_year.py --json [--days N] [--controller-mode transformer|feeder_heads|voltage]
        [--penetration 0.7] [--c-sw 0.1] [--p-min -150]
        [--uncertainty deterministic|scenario|chance|robust] [--scenarios 8] [--chance-level 0.9]

``--uncertainty`` plans with the forecast's spread (``controller.uncertainty``): at each hourly issue the
PV scenarios and the upper bound of the error model around the forecast (here the actual) are drawn
(``plant_sim.forecast.scenarios``, seed 0); the plain-HiGHS sample solves the same problem.

``--days N`` runs N days spread evenly over the year (default: all days).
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

from api import schemas as sch
from api.convert.grid_rows import grid_rows
from controller.modes import Mode, ModePolicy, run_day
from controller.problem import ControlProblem, EwhGroup, PvControl, PvGroup, SolverOptions
from controller.result import SolveResult
from controller.solve import solve
from plant_sim.timebase import STEP_MIN, STEPS_PER_DAY, STEPS_PER_HOUR

N_BUS = 20


def load_year() -> dict[str, object]:
    """Per-day 10-minute arrays: load [kW], price (D, 144), PV per kWp per bus (D, 144, 20), draw share."""
    try:
        from plant_sim.inputs.reference_data import load_reference_year

        y = load_reference_year()
        d = len(y.day_start)
        load = y.p_load_kw.sum(axis=1).reshape(d, STEPS_PER_DAY, STEP_MIN).mean(axis=2)
        pv = np.asarray(y.pv_bus_p_kw_per_kwp).reshape(d, STEPS_PER_DAY, STEP_MIN, N_BUS).mean(axis=2)
        price = np.repeat(np.asarray(y.price_eur_per_mwh).reshape(d, 24), 6, axis=1)
        share = np.asarray(y.hot_water_profile).reshape(STEPS_PER_DAY, STEP_MIN).sum(axis=1)
        hh = float(y.hot_water_kwh_per_household_day) * int(y.households_per_bus)
        bus_mean = np.asarray(y.p_load_kw).mean(axis=0)
        return dict(
            load=load,
            pv=pv,
            price=price,
            share=share,
            draw_kwh_day=hh,
            load_bus_mean_kw=bus_mean,
            inputs="reference_year",
        )
    except Exception as exc:  # noqa: BLE001 - the benchmark falls back to synthetic data, whatever failed
        return synthetic_year(str(exc))


def synthetic_year(reason: str) -> dict[str, object]:
    """Seeded synthetic year: clear-sky PV x cloudiness, double-peaked load, daily price cycle."""
    rng = np.random.default_rng(7)
    d = 365
    t = (np.arange(STEPS_PER_DAY) + 0.5) / STEPS_PER_HOUR
    doy = np.arange(d)[:, None]
    season = 0.5 - 0.5 * np.cos(2 * np.pi * (doy - 10) / 365)
    half = 4.5 + 3.5 * season
    shape = np.clip(np.cos((t[None, :] - 12.5) / half * np.pi / 2), 0, None) ** 1.3
    cloud = rng.uniform(0.2, 1.0, (d, 1))
    pv = shape * 0.8 * cloud
    pv *= 0.0983 * 24 / pv.mean() / 24
    pv = np.repeat(pv[:, :, None], N_BUS, axis=2)
    load = 200 * (0.22 + 0.12 * np.exp(-(((t - 19) / 2.5) ** 2)) + 0.08 * np.exp(-(((t - 8) / 1.5) ** 2)))
    load = load[None, :] * (1.2 - 0.3 * season) * rng.uniform(0.9, 1.1, (d, 1))
    hourly = 40 + 20 * np.sin((np.arange(24) - 9) / 24 * 2 * np.pi)
    price = np.repeat(hourly[None, :] + rng.normal(0, 5, (d, 24)), 6, axis=1)
    prof = 0.3 + np.exp(-(((t - 7.5) / 1.2) ** 2)) + 0.8 * np.exp(-(((t - 20) / 2) ** 2))
    return dict(
        load=load,
        pv=pv,
        price=price,
        share=prof / prof.sum(),
        draw_kwh_day=10.3,
        load_bus_mean_kw=np.zeros(N_BUS),
        inputs=f"synthetic ({reason})",
    )


def day_problem(
    data: dict[str, object], day: int, soc: np.ndarray, on_before: np.ndarray, args: argparse.Namespace
) -> ControlProblem:
    """The full-day problem of one day (start_step 0)."""
    kwp = args.penetration * 2607.0 * 10 / (8760 * 0.0983)
    share = np.asarray(data["share"])
    draw = share * float(data["draw_kwh_day"])  # type: ignore[arg-type]
    cap = float(data["draw_kwh_day"])  # type: ignore[arg-type]
    pv = np.asarray(data["pv"])[day] * kwp  # (144, N_BUS): each bus its own PV
    ewh = tuple(
        EwhGroup(4.5, float(soc[i]), cap, draw.copy(), float(draw[0]), bool(on_before[i]), (i,))
        for i in range(N_BUS)
    )
    pvg = tuple(PvGroup(kwp, pv[:, i].copy(), PvControl.RAMP, (i,)) for i in range(N_BUS))
    return ControlProblem(
        start_step=0,
        price_eur_per_mwh=np.asarray(data["price"])[day],
        p_load_kw=np.asarray(data["load"])[day],
        ewh_groups=ewh,
        pv_groups=pvg,
        p_min_kw=args.p_min,
        p_max_kw=220.0,
        c_sw_eur=args.c_sw,
    )


CONTROLLER_MODES = ("transformer", "feeder_heads", "voltage")


def with_spread(p: ControlProblem, issue_step: int, day: int, args: argparse.Namespace) -> ControlProblem:
    """The day problem with the PV scenarios and upper bound of the forecast issued at ``issue_step``
    (full-day arrays; the steps before the issue hold the forecast and are cut away by the policy)."""
    if args.uncertainty == "deterministic":
        return p
    from controller.uncertainty import Uncertainty, UncertaintyMode
    from plant_sim.forecast.scenarios import pv_scenarios, pv_upper_bound

    fc = np.array([g.p_forecast_kw for g in p.pv_groups]).T  # (144, S)
    kwp = np.array([g.p_rated_kw for g in p.pv_groups])
    k = issue_step
    scen = np.repeat(fc.T[None], args.scenarios, axis=0)  # (K, S, 144)
    scen[:, :, k:] = pv_scenarios(fc[k:], k, 0, day, args.scenarios, p_cap_kw=kwp).transpose(0, 2, 1)
    upper = fc.T.copy()
    upper[:, k:] = pv_upper_bound(fc[k:], k, p_cap_kw=kwp).T
    u = Uncertainty(UncertaintyMode(args.uncertainty), scen, upper, level=args.chance_level)
    return dataclasses.replace(p, uncertainty=u)


def feeder_config(data: dict[str, object], args: argparse.Namespace) -> sch.FeederConfig:
    """The reference feeder as the plant registers it in ``args.controller_mode`` (module docstring)."""
    from plant_sim.grid.feeder_io import load_reference_feeder
    from plant_sim.loop.registration import feeder_head_limits, group_buses, head_buses, network_config

    feeder = load_reference_feeder()
    if feeder.load_bus_ids.size != N_BUS:
        raise ValueError(f"the reference feeder has {feeder.load_bus_ids.size} injection buses, not {N_BUS}")
    kwp = args.penetration * 2607.0 * 10 / (8760 * 0.0983)
    p_ewh = np.full(N_BUS, 4.5)
    p_pv = np.full(N_BUS, kwp)
    profile = [float(x) for x in np.asarray(data["share"]) * float(data["draw_kwh_day"])]  # type: ignore[arg-type]
    ewh = [
        sch.EwhGroupConfig(
            group_id=f"ewh-{i + 1}",
            members=[i],
            p_rated_kw=4.5,
            soc_max_kwh=float(data["draw_kwh_day"]),  # type: ignore[arg-type]
            draw_profile_kwh=profile,
            buses=group_buses(feeder, np.array([i]), p_ewh),
        )
        for i in range(N_BUS)
    ]
    pv = [
        sch.PvGroupConfig(
            group_id=f"pv-{i + 1}",
            members=[i],
            p_rated_kw=kwp,
            buses=group_buses(feeder, np.array([i]), p_pv),
        )
        for i in range(N_BUS)
    ]
    heads = []
    if args.controller_mode == "feeder_heads":
        n_heads = len(head_buses(feeder))
        lows = args.p_min_head if args.p_min_head else [args.p_min / 2] * n_heads
        heads = feeder_head_limits(feeder, [float(x) for x in lows], 220.0)
    return sch.FeederConfig(
        p_min_kw=args.p_min,
        p_max_kw=220.0,
        c_sw_eur=args.c_sw,
        ewh_groups=ewh,
        pv_groups=pv,
        controller_mode=args.controller_mode,
        network=network_config(feeder, np.asarray(data["load_bus_mean_kw"])),
        feeder_heads=heads,
        v_rise_limit_pu=args.v_rise_limit,
        v_margin_pu=args.v_margin,
    )


def stage_of(termination: str) -> str:
    """Which stage of the fast route answered (:mod:`controller.fast_route`), from its termination text."""
    if termination.startswith("dp"):
        return "dp"
    if termination.startswith("compact milp"):
        return "compact_milp"
    if termination.startswith("colgen"):
        return "colgen+pruned_milp" if "milp" in termination else "colgen"
    return termination.split(":")[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--days", type=int, default=0, help="days spread over the year (0: all)")
    ap.add_argument("--day-list", type=int, nargs="+", default=None, help="these days of the year instead")
    ap.add_argument("--penetration", type=float, default=0.7)
    ap.add_argument("--c-sw", type=float, default=0.1)
    ap.add_argument("--p-min", type=float, default=-150.0)
    ap.add_argument("--time-limit", type=float, default=1.8, help="fast route time limit per solve [s]")
    ap.add_argument("--gap", type=float, default=1e-4, help="relative MIP gap")
    ap.add_argument(
        "--naive-every", type=int, default=25, help="solve every n-th problem also by plain HiGHS"
    )
    ap.add_argument("--naive-time-limit", type=float, default=20.0)
    ap.add_argument("--controller-mode", choices=CONTROLLER_MODES, default="transformer")
    ap.add_argument(
        "--p-min-head", type=float, nargs="+", default=None, help="p_min per feeder head [kW] (feeder order)"
    )
    ap.add_argument("--v-rise-limit", type=float, default=0.03, help="voltage-rise limit [p.u.]")
    ap.add_argument("--v-margin", type=float, default=1e-4, help="planning margin below the limit [p.u.]")
    ap.add_argument("--profile-out", default=None, help="write cProfile stats of the solves to this file")
    ap.add_argument(
        "--uncertainty",
        choices=("deterministic", "scenario", "chance", "robust"),
        default="deterministic",
        help="plan with the spread of the forecast: PV scenarios and the upper bound of the error model "
        "around the (actual) forecast, drawn at each hourly issue (plant_sim.forecast.scenarios, seed 0)",
    )
    ap.add_argument("--scenarios", type=int, default=8, help="PV scenarios per issue")
    ap.add_argument("--chance-level", type=float, default=0.9)
    args = ap.parse_args()

    data = load_year()
    cfg = feeder_config(data, args) if args.controller_mode != "transformer" else None
    n_days = np.asarray(data["load"]).shape[0]
    days = (
        np.asarray(args.day_list)
        if args.day_list
        else np.arange(n_days)
        if args.days <= 0
        else np.unique(np.linspace(0, n_days - 1, args.days).round().astype(int))
    )
    rng = np.random.default_rng(42)
    soc = rng.uniform(0.3, 0.9, N_BUS) * float(data["draw_kwh_day"])  # type: ignore[arg-type]
    onb = np.zeros(N_BUS, dtype=bool)
    policy = ModePolicy(Mode.MPC)
    opts = SolverOptions(route="fast", time_limit_s=args.time_limit, mip_rel_gap=args.gap, threads=1)
    times: list[float] = []
    cpu: list[float] = []
    gaps: list[float] = []
    kinds = {"dp": 0, "milp": 0}
    statuses: dict[str, int] = {}
    prof_n: dict[str, int] = {}
    prof_s: dict[str, float] = {}
    naive_t: list[float] = []
    fast_t_sample: list[float] = []
    rel_diff: list[float] = []
    signed: list[float] = []
    naive_status: dict[str, int] = {}
    cpu_by: dict[str, float] = {}
    fallbacks: list[int] = []
    where: list[tuple[int, int, str, str]] = []  # (day, hour, status, termination) per solve
    current_day = [0]
    count = 0

    def timed_solve(p: ControlProblem, o: SolverOptions) -> SolveResult:
        nonlocal count
        t = time.perf_counter()
        c = time.process_time()
        r = solve(p, o)
        dt = time.perf_counter() - t
        cpu.append(time.process_time() - c)
        times.append(dt)
        gaps.append(r.mip_gap)
        where.append(
            (int(current_day[0]), int(p.start_step) // STEPS_PER_HOUR, r.status.value, r.termination)
        )
        kinds["dp" if r.termination.startswith("dp") else "milp"] += 1
        kind = stage_of(r.termination)
        if r.schedule is None:
            fallbacks.append(count)
        cpu_by[kind] = cpu_by.get(kind, 0.0) + cpu[-1]
        prof_n[kind] = prof_n.get(kind, 0) + 1
        prof_s[kind] = prof_s.get(kind, 0.0) + dt
        statuses[r.status.value] = statuses.get(r.status.value, 0) + 1
        if count % args.naive_every == 0:
            t = time.perf_counter()
            nv = solve(
                p, SolverOptions(route="highs", time_limit_s=args.naive_time_limit, mip_rel_gap=args.gap)
            )
            naive_t.append(time.perf_counter() - t)
            fast_t_sample.append(dt)
            naive_status[nv.status.value] = naive_status.get(nv.status.value, 0) + 1
            if nv.has_solution and r.has_solution:
                a = r.objective_eur + r.slack_penalty_eur
                b = nv.objective_eur + nv.slack_penalty_eur
                signed.append((a - b) / max(abs(b), 1e-9))
                if nv.status.value == "optimal":  # compare optima only where the naive route proved one
                    rel_diff.append(abs(a - b) / max(abs(b), 1e-9))
        count += 1
        return r

    def problem_of(d: int) -> ControlProblem:
        p = day_problem(data, d, soc, onb, args)
        if cfg is None:
            return p
        return dataclasses.replace(p, grid_rows=grid_rows(cfg, np.asarray(p.p_load_kw, dtype=float)))

    profiler = None
    if args.profile_out:
        import cProfile

        profiler = cProfile.Profile()
        profiler.enable()
    t_all = time.perf_counter()
    c_all = time.process_time()
    for d in days:
        day_p = problem_of(int(d))
        current_day[0] = int(d)

        def day_at(k: int, day_p: ControlProblem = day_p, d: int = int(d)) -> ControlProblem:
            return with_spread(day_p, k, d, args)

        run = run_day(policy, day_at, opts, timed_solve)
        soc = run.soc_kwh[:, -1].clip(0.0, None)
        onb = run.ewh_on[:, -1].copy()
    wall = time.perf_counter() - t_all
    cpu_all = time.process_time() - c_all
    if profiler is not None:
        profiler.disable()
        profiler.dump_stats(args.profile_out)
    ms = np.array(times) * 1000.0
    solve_total = float(np.sum(times))
    naive_per = float(np.mean(naive_t)) if naive_t else float("nan")
    fast_per_sample = float(np.mean(fast_t_sample)) if fast_t_sample else float("nan")
    out = {
        "inputs": data["inputs"],
        "days": len(days),
        "days_in_year": int(n_days),
        "solves": len(times),
        "total_seconds": round(solve_total, 3),
        "year_seconds_estimate": round(solve_total / len(days) * n_days, 1),
        "controller_mode": args.controller_mode,
        "grid_rows": 0 if cfg is None else len(grid_rows(cfg, np.zeros(STEPS_PER_DAY))),
        "wall_seconds_incl_naive": round(wall, 3),
        "cpu_seconds_incl_naive": round(cpu_all, 3),
        "cpu_total_seconds": round(float(np.sum(cpu)), 3),
        "cpu_year_seconds_estimate": round(float(np.sum(cpu)) / len(days) * n_days, 1),
        "cpu_p50_ms": round(float(np.percentile(np.array(cpu) * 1000.0, 50)), 2),
        "cpu_p99_ms": round(float(np.percentile(np.array(cpu) * 1000.0, 99)), 2),
        "cpu_max_ms": round(float(np.max(cpu)) * 1000.0, 2),
        "p50_ms": round(float(np.percentile(ms, 50)), 2),
        "p99_ms": round(float(np.percentile(ms, 99)), 2),
        "max_ms": round(float(ms.max()), 2),
        "max_gap": float(np.max(gaps)),
        "share_dp": round(kinds["dp"] / len(times), 4),
        "statuses": statuses,
        "fallbacks": len(fallbacks),
        "hardest": [
            {
                "day": where[i][0],
                "hour": where[i][1],
                "ms": round(float(ms[i]), 1),
                "cpu_ms": round(cpu[i] * 1000.0, 1),
                "status": where[i][2],
                "gap": float(gaps[i]),
                "stage": stage_of(where[i][3]),
            }
            for i in np.argsort(-np.asarray(cpu))[:12]
        ],
        "profile": {
            k: {"solves": prof_n[k], "seconds": round(prof_s[k], 2), "cpu_seconds": round(cpu_by[k], 2)}
            for k in sorted(prof_n)
        },
        "naive_samples": len(naive_t),
        "naive_statuses": naive_status,
        "naive_seconds_per_solve": round(naive_per, 4),
        "fast_seconds_per_solve_on_sample": round(fast_per_sample, 4),
        "speedup_vs_naive": round(naive_per / float(np.mean(times)), 2),
        "speedup_vs_naive_on_sample": round(naive_per / fast_per_sample, 2),
        "objective_max_rel_diff_vs_naive": float(np.max(rel_diff)) if rel_diff else float("nan"),
        "objective_rel_diff_fast_minus_naive_min_max": [float(np.min(signed)), float(np.max(signed))]
        if signed
        else None,
        "naive_compared_optimal": len(rel_diff),
        "naive_compared_any_incumbent": len(signed),
        "params": {
            "penetration": args.penetration,
            "c_sw_eur": args.c_sw,
            "p_min_kw": args.p_min,
            "p_max_kw": 220.0,
            "time_limit_s": args.time_limit,
            "mip_rel_gap": args.gap,
            "naive_time_limit_s": args.naive_time_limit,
            "controller_mode": args.controller_mode,
            "p_min_head_kw": args.p_min_head,
            "v_rise_limit_pu": args.v_rise_limit,
            "v_margin_pu": args.v_margin,
            "uncertainty": args.uncertainty,
            "scenarios": args.scenarios,
            "chance_level": args.chance_level,
        },
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:36s} {v}")


if __name__ == "__main__":
    main()
