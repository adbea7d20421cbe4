"""Benchmark: a whole year (525,600 minutes) of AC power flow on the reference feeder, against pandapower.

Usage::

    .venv/bin/python benchmarks/powerflow.py --json          # one JSON object on stdout
    .venv/bin/python benchmarks/powerflow.py                 # the same as a readable table

Inputs: the embedded reference year (``plant_sim.inputs.reference_data.load_reference_year()``: passive load
and PV per kWp, EWHs not included) at ``--kwp-per-household`` (default 1.5 kWp, i.e. 15 kWp per bus) if it
can be loaded; otherwise a seeded synthetic year (documented in ``synthetic_year``). If the reference year
has fewer than 525,600 minutes (days dropped by the missing-data rule), it is wrapped around to 525,600 so
the timing is always for a full year. The year is solved ``--repeat`` times (default 3) and
``year_seconds`` is the fastest run (as :mod:`timeit` does: other processes only ever slow a run down);
every run's wall time and the CPU time are reported too. Our engine:
:func:`plant_sim.grid.powerflow.run_power_flow` (power-grid-model batch, iterative current, full float32
voltage matrix kept). pandapower: ``runpp`` Newton-Raphson
(lightsim2grid off, numba off, 1e-10 MVA, flat start) on a sample of snapshots of the same inputs, the net
built once and only the loads changed per snapshot; the sample includes the strongest reverse flow.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
import zipfile

import numpy as np
from scipy.signal import lfilter

from plant_sim.timebase import DAYS_PER_YEAR, MINUTES_PER_DAY, MINUTES_PER_HOUR

MINUTES_PER_YEAR = int(DAYS_PER_YEAR) * MINUTES_PER_DAY


def synthetic_year(n_bus: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]:
    """A seeded stand-in year: (p_load_kw, q_load_kvar, pv_p_kw_per_kwp, pv_q_kvar_per_kwp, source).

    Passive load per bus (10 households): a morning and an evening bump, winter 30 % above summer,
    log-normal minute noise per bus, scaled to 22,310 kWh per bus and year, cos phi 0.97. PV per kWp:
    a sine bell between sunrise and sunset (day length 8 to 16 h over the year) times a random cloud
    factor (AR(1) per minute around 0.7, clipped to [0.1, 1]), scaled to a 9.83 % capacity factor, cos phi 1.
    """
    rng = np.random.default_rng(seed)
    minute = np.arange(MINUTES_PER_YEAR)
    hour = (minute % MINUTES_PER_DAY) / MINUTES_PER_HOUR
    day = minute // MINUTES_PER_DAY
    season = np.cos(2 * np.pi * (day + 10) / 365.0)  # +1 in winter
    shape = 0.35 + 0.5 * np.exp(-(((hour - 7.5) / 1.5) ** 2)) + 0.9 * np.exp(-(((hour - 19.0) / 2.5) ** 2))
    shape = shape * (1 + 0.15 * season)
    noise = rng.lognormal(0.0, 0.35, (MINUTES_PER_YEAR, n_bus)).astype(np.float64)
    p_load = shape[:, None] * noise
    p_load *= 22_310.0 / (p_load.sum(axis=0, keepdims=True) / 60.0)
    q_load = p_load * np.tan(np.arccos(0.97))
    half_day_h = 6.0 + 2.0 * (-season)  # 4 h..8 h half day length (winter short)
    x = (hour - 12.0) / half_day_h
    bell = np.where(np.abs(x) < 1, np.cos(np.pi * x / 2), 0.0)
    eps = rng.normal(0.0, 0.08, MINUTES_PER_YEAR)
    cloud = np.clip(0.7 + lfilter([1.0], [1.0, -0.98], eps), 0.1, 1.0)  # AR(1) around 0.7
    pv = bell * cloud
    pv *= 0.0983 * MINUTES_PER_YEAR / pv.sum()
    return p_load, q_load, pv, np.zeros_like(pv), "synthetic (benchmarks/powerflow.py: synthetic_year)"


def reference_inputs(n_bus: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]:
    """The embedded reference year if it loads, else :func:`synthetic_year` (the reason is in ``source``)."""
    from plant_sim.errors import PlantSimError

    try:
        from plant_sim.inputs.reference_data import load_reference_year

        year = load_reference_year()
    except (ImportError, OSError, PlantSimError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        p, q, pv, pvq, source = synthetic_year(n_bus)
        return p, q, pv, pvq, f"{source}; reference year unavailable: {type(exc).__name__}"
    if year.p_load_kw.shape[1] != n_bus:
        p, q, pv, pvq, source = synthetic_year(n_bus)
        return p, q, pv, pvq, f"{source}; reference year has {year.p_load_kw.shape[1]} buses"
    reps = -(-MINUTES_PER_YEAR // year.n_minutes)
    wrap = np.arange(MINUTES_PER_YEAR) % year.n_minutes
    source = "plant_sim.inputs.reference_data.load_reference_year()"
    if reps > 1 or year.n_minutes != MINUTES_PER_YEAR:
        source += f" ({year.n_minutes} minutes, wrapped around to {MINUTES_PER_YEAR})"
    return (
        np.asarray(year.p_load_kw)[wrap],
        np.asarray(year.q_load_kvar)[wrap],
        np.asarray(year.pv_p_kw_per_kwp)[wrap],
        np.asarray(year.pv_q_kvar_per_kwp)[wrap],
        source,
    )


def peak_rss_mb() -> float:
    """Peak resident set size of this process [MiB] (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="year-long power flow benchmark")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--kwp-per-household", type=float, default=1.5, help="PV per household [kWp]")
    parser.add_argument("--threads", type=int, default=2, help="PGM threads (1 sequential, 0 all)")
    parser.add_argument("--samples", type=int, default=30, help="pandapower snapshots")
    parser.add_argument("--repeat", type=int, default=3, help="year runs; year_seconds is the fastest")
    parser.add_argument(
        "--method", default="iterative_current", choices=["iterative_current", "newton_raphson"]
    )
    args = parser.parse_args(argv)

    from plant_sim.grid.feeder_io import load_reference_feeder, to_pandapower
    from plant_sim.grid.powerflow import run_power_flow

    feeder = load_reference_feeder()
    p_load, q_load, pv_p, pv_q, source = reference_inputs(feeder.n_load_bus)
    kwp_per_bus = args.kwp_per_household * feeder.households.astype(float)
    p_kw = p_load - pv_p[:, None] * kwp_per_bus[None, :]
    q_kvar = q_load - pv_q[:, None] * kwp_per_bus[None, :]
    del p_load, q_load

    load_average = os.getloadavg()[0]
    runs, cpu_runs = [], []
    for _ in range(max(1, args.repeat)):
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_power_flow(feeder, p_kw, q_kvar, method=args.method, threads=args.threads)
        runs.append(time.perf_counter() - t0)
        cpu_runs.append(time.process_time() - c0)
    year_seconds = min(runs)
    year_cpu_seconds = min(cpu_runs)

    import pandapower as pp

    rng = np.random.default_rng(0)
    sample = np.unique(
        np.r_[np.argmin(res.p_slack_kw), np.argmax(res.p_slack_kw), rng.choice(len(p_kw), args.samples - 2)]
    )
    net = to_pandapower(feeder, p_kw[0], q_kvar[0])
    pp.runpp(
        net, algorithm="nr", lightsim2grid=False, tolerance_mva=1e-10, init="flat", numba=False
    )  # warm-up
    dv = np.empty(len(sample))
    dloss = np.empty(len(sample))
    elapsed = 0.0
    for i, t in enumerate(sample):
        net.load["p_mw"] = p_kw[t] / 1e3
        net.load["q_mvar"] = q_kvar[t] / 1e3
        t1 = time.perf_counter()
        pp.runpp(net, algorithm="nr", lightsim2grid=False, tolerance_mva=1e-10, init="flat", numba=False)
        elapsed += time.perf_counter() - t1
        v_ref = net.res_bus["vm_pu"].to_numpy()[feeder.load_mask]
        dv[i] = np.max(np.abs(res.v_pu[t].astype(np.float64) - v_ref))
        loss_ref = float(net.res_line["pl_mw"].sum()) * 1e3
        dloss[i] = abs(res.p_loss_kw[t] - loss_ref) / loss_ref
    pp_per_snapshot = elapsed / len(sample)

    out = {
        "year_seconds": round(year_seconds, 3),
        "year_cpu_seconds": round(year_cpu_seconds, 3),
        "year_seconds_runs": [round(t, 3) for t in runs],
        "load_average_1min_before": round(load_average, 2),
        "snapshots": len(p_kw),
        "n_bus": int(feeder.n_bus),
        "method": args.method,
        "threads": args.threads,
        "pandapower_seconds_per_snapshot": pp_per_snapshot,
        "pandapower_year_seconds_extrapolated": round(pp_per_snapshot * len(p_kw), 1),
        "speedup_vs_pandapower": round(pp_per_snapshot * len(p_kw) / year_seconds, 1),
        "pandapower_samples": len(sample),
        "max_abs_dv_pu": float(dv.max()),
        "max_rel_loss_error": float(dloss.max()),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "inputs": source,
        "kwp_per_household": args.kwp_per_household,
        "p_slack_min_kw": round(float(res.p_slack_kw.min()), 2),
        "v_max_pu": round(float(res.v_max_pu.max()), 5),
        "v_min_pu": round(float(res.v_min_pu.min()), 5),
        "losses_kwh": round(float(res.p_loss_kw.sum()) / 60.0, 1),
    }
    if args.json:
        sys.stdout.write(json.dumps(out) + "\n")
    else:
        for key, value in out.items():
            sys.stdout.write(f"{key:40s} {value}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
