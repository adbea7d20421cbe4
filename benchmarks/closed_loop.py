"""Closed-loop benchmark (not a test): the plant in this process, the controller as ``pvdr serve`` over HTTP.

Starts ``pvdr serve`` as a subprocess on a free 127.0.0.1 port with a fresh SQLite file and an admin key,
then runs :class:`plant_sim.loop.closed_loop.ClosedLoop` (the reference year and feeder, ``--mode`` at
``--penetration``) against it through :class:`api.client.ControllerClient` over an ``httpx.Client``, the
same code path as ``pvdr simulate --controller-url``. Prints ``wall_seconds`` (the loop, from registering
the feeder to the last minute), ``solve_seconds`` (solver time reported by the service),
``http_seconds`` (time spent waiting for answers, solve included), ``powerflow_seconds`` (the plant's
minute blocks: EWH physics, guard and AC power flow), ``startup_seconds`` (service start) and the
summary numbers of :func:`plant_sim.loop.summary.summarise` and ``invariants`` (every check of
:mod:`plant_sim.loop.invariants` over the whole run, with ``all_hold``).

Usage::

    python benchmarks/closed_loop.py --json [--days N] [--start-day 0] [--penetration 0.7] [--mode mpc]
        [--c-sw 0.0] [--executor thread|process] [--workers 1] [--deadline-s 5]

Without ``--days`` the whole year (363 kept days of the reference data) is run. Traffic goes to 127.0.0.1
only; the service is stopped on exit, also on SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import _service  # noqa: E402

from api.client import ControllerClient  # noqa: E402
from plant_sim.grid.feeder_io import load_reference_feeder  # noqa: E402
from plant_sim.inputs.pv_minute import DEFAULT_PV_MINUTE_MODEL, PV_MINUTE_MODELS  # noqa: E402
from plant_sim.inputs.reference_data import load_reference_year  # noqa: E402
from plant_sim.loop.closed_loop import ClosedLoop, Scenario  # noqa: E402
from plant_sim.loop.invariants import invariants_report  # noqa: E402
from plant_sim.loop.summary import summarise  # noqa: E402
from plant_sim.studies.backflow_limit import REFERENCE_P_MIN_KW  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--days", type=int, default=None, help="number of days (default: the whole year)")
    ap.add_argument("--start-day", type=int, default=0, help="index of the first kept day")
    ap.add_argument("--penetration", type=float, default=0.7)
    ap.add_argument("--mode", default="mpc", choices=["perfect", "day_ahead", "mpc", "no_dr"])
    ap.add_argument("--c-sw", type=float, default=0.0, help="switching penalty per action [EUR]")
    ap.add_argument(
        "--p-min-kw", type=float, default=None, help="backflow limit [kW] (default: derived for the PV model)"
    )
    ap.add_argument("--pv-minute-model", default=DEFAULT_PV_MINUTE_MODEL, choices=list(PV_MINUTE_MODELS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--executor", choices=["process", "thread"], default="thread")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument(
        "--deadline-s",
        type=float,
        default=5.0,
        help="default answer deadline of the service [s]",
    )
    ap.add_argument("--progress", action="store_true", help="print one line per simulated day to stderr")
    args = ap.parse_args()
    # SIGTERM -> SystemExit, so the ``finally`` below stops the service.
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))

    tmp = Path(tempfile.mkdtemp(prefix="pvdr-closed-loop-"))
    t0 = time.perf_counter()
    serve_args = ["--solver-executor", args.executor, "--solver-workers", str(args.workers)]
    service = _service.start(tmp, serve_args, env={"PVDR_DEADLINE_DEFAULT_S": str(args.deadline_s)})
    base_url, token = service.base_url, service.token
    try:
        _service.wait_healthy(service)
        startup_s = time.perf_counter() - t0
        year = load_reference_year(seed=args.seed, pv_minute_model=args.pv_minute_model)
        feeder = load_reference_feeder()
        p_min_kw = REFERENCE_P_MIN_KW[args.pv_minute_model] if args.p_min_kw is None else args.p_min_kw
        scenario = Scenario(
            mode=args.mode,
            penetration=args.penetration,
            p_min_kw=p_min_kw,
            start_day=args.start_day,
            n_days=args.days,
            c_sw_eur=args.c_sw,
            seed=args.seed,
            feeder_id="bench",
        )
        with httpx.Client(base_url=base_url, timeout=120.0) as http:
            client = ControllerClient(http, token, retries=8, backoff_s=0.5)
            t_run = time.perf_counter()

            def progress(done_h: int, total_h: int) -> None:
                if args.progress and done_h % 24 == 0:
                    elapsed_s = time.perf_counter() - t_run
                    eta_s = elapsed_s / done_h * (total_h - done_h)
                    msg = f"day {done_h // 24}/{total_h // 24}: {elapsed_s:.0f} s, ETA {eta_s:.0f} s"
                    print(msg, file=sys.stderr, flush=True)

            result = ClosedLoop(year, feeder, scenario, client).run(progress=progress)
    finally:
        _service.stop(service)
    summary = summarise(result, feeder.has_ewh)
    out = {
        "wall_seconds": result.wall_seconds,
        "solve_seconds": result.solve_seconds,
        "http_seconds": result.http_seconds,
        "powerflow_seconds": result.powerflow_seconds,
        "startup_seconds": startup_s,
        "executor": f"{args.executor} x{args.workers}",
        "pv_minute_model": args.pv_minute_model,
        "p_min_kw": p_min_kw,
        "cpu_count": os.cpu_count(),
        **{k: v for k, v in summary.items() if not k.endswith("_seconds")},
        "invariants": invariants_report(result, feeder.has_ewh),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>28}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
