"""Validation: the linearised voltage rise (LinDistFlow) against the AC power flow over the reference year.

Usage::

    .venv/bin/python benchmarks/linear_voltage.py            # a table
    .venv/bin/python benchmarks/linear_voltage.py --json     # one JSON object on stdout

Operating set: the embedded reference year (``load_reference_year()``, PV minute model ``wvm``: each bus its
own minute PV) on the reference feeder, the heaters on the no-DR schedule (the controller's spot-price plan
run in closed loop without PV, ``plant_sim.loop.no_dr_schedule``, computed once), at the PV penetrations
``--penetrations`` (default 30, 45, 60, 70 %; PV per household from the year's capacity factor and the
consumption of passive load and heaters, as the reproduction does). Every daylight minute (some PV at some
bus) is one snapshot; ``--days N`` keeps N days spread evenly over the year instead of all of them.

For every snapshot, the AC rise is ``v_pu - v_slack_pu`` at each injection bus from
:class:`plant_sim.grid.powerflow.PowerFlowEngine` (iterative current, 1e-8 p.u., float64), and the linear rise
is :func:`controller.linear_voltage.predict_rise_pu` of the same injections on
:func:`plant_sim.grid.network_model.network_from_feeder`, linearised at ``--v-lin-pu`` (default:
:func:`controller.linear_voltage.safe_linearisation_pu` of the busbar voltage and ``--rise-limit``, 1.025
p.u.; ``--v-lin-pu 1.01``, the busbar voltage, gives the tangent model). The error is ``linear - AC`` [p.u.]:
positive means the model overstates the rise (conservative). Statistics over the node-minutes whose AC rise
exceeds ``--rise-threshold`` (default 0.02 p.u.): at every bus, in the near-limit band ``--band`` (default
0.025 < AC rise <= 0.035 p.u.), at the far-end buses, and over the per-minute highest rise; and over every
daylight node-minute. Each gives the max and p99 of ``|error|``, the mean signed error (bias), and the largest
understatement ``max(AC - linear)`` (0 if the model never understates). Against the limit ``--rise-limit``
(default 0.03 p.u.): ``missed_node_minutes`` (AC above the limit, model not; must be 0) and
``false_alarm_node_minutes`` (model above the limit, AC not: what the model's conservatism costs).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import cpu_model, git_commit


def error_stats(err_pu: np.ndarray) -> dict[str, float | int]:
    """Statistics of ``linear - AC`` errors [p.u.]: count, max and p99 of |error|, bias, largest
    understatement (``max(-error)``, 0 if none)."""
    e = np.asarray(err_pu, dtype=float).ravel()
    if e.size == 0:
        return {"n": 0, "max_abs_pu": 0.0, "p99_abs_pu": 0.0, "bias_pu": 0.0, "max_under_pu": 0.0}
    a = np.abs(e)
    return {
        "n": int(e.size),
        "max_abs_pu": float(a.max()),
        "p99_abs_pu": float(np.quantile(a, 0.99)),
        "bias_pu": float(e.mean()),
        "max_under_pu": float(max(0.0, (-e).max())),
    }


def evenly_spaced_days(n_days_total: int, n_days: int) -> np.ndarray:
    """``n_days`` day indices spread evenly over ``0..n_days_total-1`` (all of them if ``n_days`` <= 0)."""
    if n_days <= 0 or n_days >= n_days_total:
        return np.arange(n_days_total)
    return np.unique(np.linspace(0, n_days_total - 1, n_days).round().astype(int))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="linearised voltage rise vs AC power flow, reference year")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--penetrations", type=float, nargs="+", default=[0.30, 0.45, 0.60, 0.70], help="PV penetrations [-]"
    )
    parser.add_argument("--days", type=int, default=0, help="days spread evenly over the year (0: all)")
    parser.add_argument(
        "--rise-threshold", type=float, default=0.02, help="minutes that matter: AC rise [p.u.]"
    )
    parser.add_argument(
        "--band", type=float, nargs=2, default=[0.025, 0.035], help="near-limit band of the AC rise [p.u.]"
    )
    parser.add_argument("--rise-limit", type=float, default=0.03, help="voltage-rise limit [p.u.]")
    parser.add_argument(
        "--v-lin-pu", type=float, default=None, help="linearisation voltage (default: the safe point)"
    )
    parser.add_argument("--pv-minute-model", default="wvm")
    parser.add_argument("--threads", type=int, default=2, help="power-flow threads")
    args = parser.parse_args(argv)

    from api.inprocess import direct_client
    from controller.linear_voltage import predict_rise_pu, safe_linearisation_pu, voltage_sensitivity
    from plant_sim.devices.ewh import EwhParams
    from plant_sim.grid.feeder_geometry import rooftop_positions_m
    from plant_sim.grid.feeder_io import load_reference_feeder
    from plant_sim.grid.network_model import injection_kw, network_from_feeder
    from plant_sim.grid.powerflow import PowerFlowEngine
    from plant_sim.inputs.reference_data import load_reference_year
    from plant_sim.loop.no_dr_schedule import no_dr_schedule
    from plant_sim.studies.dachcz import kwp_per_household_at_penetration

    say = (lambda _m: None) if args.json else (lambda m: print(m, file=sys.stderr, flush=True))
    t_start = time.perf_counter()
    feeder = load_reference_feeder()
    year = load_reference_year(
        pv_minute_model=args.pv_minute_model, site_positions_m=rooftop_positions_m(feeder)
    )
    days = evenly_spaced_days(year.n_days, args.days)
    say(f"no-DR heater schedule over {days.size} days (closed loop, in-process controller)")
    t0 = time.perf_counter()
    with direct_client() as client:
        blocks = tuple((int(d), 1) for d in days) if days.size < year.n_days else None
        schedule = no_dr_schedule(year, feeder, client, blocks=blocks)
    schedule_s = time.perf_counter() - t0
    rows = schedule.minute_index
    ewh = EwhParams()
    consumption = year.passive_kwh_per_household_year + 365.0 * ewh.demand_kwh_per_household_day
    pv = np.asarray(year.pv_bus_p_kw_per_kwp)[rows]
    daylight = np.any(pv > 0, axis=1)
    pv = pv[daylight]
    pv_q = np.asarray(year.pv_bus_q_kvar_per_kwp)[rows][daylight]
    p_base = (np.asarray(year.p_load_kw)[rows] + schedule.ewh_p_kw)[daylight]
    q_base = np.asarray(year.q_load_kvar)[rows][daylight]

    network = network_from_feeder(feeder)
    v_lin = (
        safe_linearisation_pu(feeder.v_slack_pu, args.rise_limit) if args.v_lin_pu is None else args.v_lin_pu
    )
    sens = voltage_sensitivity(network, v_lin_pu=v_lin)
    far = np.isin(network.injection_bus_ids, network.far_end_bus_ids)
    engine = PowerFlowEngine(feeder)
    households = feeder.households.astype(float) * (feeder.pv_share > 0)

    results = []
    powerflow_s = linear_s = 0.0
    for pen in args.penetrations:
        kwp_hh = kwp_per_household_at_penetration(pen, year.capacity_factor, consumption)
        kwp = kwp_hh * households
        p_kw = p_base - pv * kwp[None, :]
        q_kvar = q_base - pv_q * kwp[None, :]
        say(f"{100 * pen:.0f} %: {kwp_hh:.3f} kWp per household, {p_kw.shape[0]} daylight minutes")
        t1 = time.perf_counter()
        res = engine.run(p_kw, q_kvar, keep_v=True, v_dtype=np.float64, threads=args.threads)
        powerflow_s += time.perf_counter() - t1
        assert res.v_pu is not None
        rise_ac = res.v_pu - feeder.v_slack_pu
        t2 = time.perf_counter()
        rise_lin = predict_rise_pu(sens, injection_kw(p_kw), injection_kw(q_kvar))
        linear_s += time.perf_counter() - t2
        err = rise_lin - rise_ac
        hot = rise_ac > args.rise_threshold
        band = (rise_ac > args.band[0]) & (rise_ac <= args.band[1])
        max_ac, max_lin = rise_ac.max(axis=1), rise_lin.max(axis=1)
        hot_minutes = max_ac > args.rise_threshold
        results.append(
            {
                "penetration_pct": round(100 * pen, 3),
                "kwp_per_household": kwp_hh,
                "daylight_minutes": int(p_kw.shape[0]),
                "max_rise_ac_pu": float(max_ac.max()),
                "max_rise_linear_pu": float(max_lin.max()),
                "minutes_over_limit_ac": int((max_ac > args.rise_limit).sum()),
                "minutes_over_limit_linear": int((max_lin > args.rise_limit).sum()),
                "missed_node_minutes": int(
                    ((rise_ac > args.rise_limit) & (rise_lin <= args.rise_limit)).sum()
                ),
                "false_alarm_node_minutes": int(
                    ((rise_lin > args.rise_limit) & (rise_ac <= args.rise_limit)).sum()
                ),
                "all_buses": error_stats(err[hot]),
                "near_limit_band": error_stats(err[band]),
                "far_end_buses": error_stats(err[hot & far[None, :]]),
                "max_rise_per_minute": error_stats((max_lin - max_ac)[hot_minutes]),
                "every_daylight_node_minute": error_stats(err),
            }
        )

    worst_under = max(r["all_buses"]["max_under_pu"] for r in results)
    worst_abs = max(r["all_buses"]["max_abs_pu"] for r in results)
    worst_under_any = max(r["every_daylight_node_minute"]["max_under_pu"] for r in results)
    out = {
        "benchmark": "linear_voltage",
        "date_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M"),
        "commit": git_commit(),
        "cpu": cpu_model(),
        "feeder": feeder.name,
        "pv_minute_model": args.pv_minute_model,
        "days": int(days.size),
        "rise_threshold_pu": args.rise_threshold,
        "band_pu": args.band,
        "rise_limit_pu": args.rise_limit,
        "v_lin_pu": v_lin,
        "v_slack_pu": feeder.v_slack_pu,
        "switches_per_ewh_per_day": schedule.switches_per_ewh_per_day,
        "penetrations": results,
        "worst_max_abs_pu": worst_abs,
        "worst_max_under_pu": worst_under,
        "worst_max_under_any_daylight_pu": worst_under_any,
        "schedule_seconds": round(schedule_s, 1),
        "powerflow_seconds": round(powerflow_s, 1),
        "linear_seconds": round(linear_s, 2),
        "wall_seconds": round(time.perf_counter() - t_start, 1),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(
        f"\nlinearised voltage rise vs AC power flow: {out['days']} days, PV {out['pv_minute_model']}, "
        f"no-DR heaters, v_lin {v_lin:g} p.u.; node-minutes with AC rise > {args.rise_threshold:g} p.u."
    )
    print(f"{out['date_utc']} UTC, commit {out['commit']}, {out['cpu']}\n")
    head = f"{'pen':>5} {'set':<14} {'n':>9} {'max|e|':>9} {'p99|e|':>9} {'bias':>9} {'max under':>10}"
    print(head)
    print("-" * len(head))
    for r in results:
        for key, label in (
            ("all_buses", "all buses"),
            ("near_limit_band", "band"),
            ("far_end_buses", "far ends"),
            ("max_rise_per_minute", "minute max"),
        ):
            s = r[key]
            print(
                f"{r['penetration_pct']:>4.0f}% {label:<14} {s['n']:>9d} {s['max_abs_pu']:>9.5f} "
                f"{s['p99_abs_pu']:>9.5f} {s['bias_pu']:>+9.5f} {s['max_under_pu']:>10.2e}"
            )
        print(
            f"{'':>5} max rise AC {r['max_rise_ac_pu']:.4f}, linear {r['max_rise_linear_pu']:.4f}; "
            f"minutes over the limit: AC {r['minutes_over_limit_ac']}, "
            f"linear {r['minutes_over_limit_linear']}; "
            f"node-minutes missed {r['missed_node_minutes']}, false alarms {r['false_alarm_node_minutes']}"
        )
    print(
        f"\nworst |error| {worst_abs:.5f} p.u., worst understatement {worst_under:.2e} p.u. "
        f"(any daylight node-minute: {worst_under_any:.2e} p.u.); "
        f"schedule {out['schedule_seconds']} s, power flow {out['powerflow_seconds']} s, "
        f"linear {out['linear_seconds']} s, wall {out['wall_seconds']} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
