"""Speed-up of the reproduction's sweeps from 1 to 2 workers (docs/benchmarks.md, "Reproduction").

Runs the same small sweep (closed loops at several penetrations on one June day, no cache) on a Dask
LocalCluster with 1 and with 2 workers, after a warm-up task per worker so that the timed part is the
sweep and not the workers' imports, and prints one JSON object.

    .venv/bin/python benchmarks/reproduce.py [--tasks 6] [--day 170]
"""

from __future__ import annotations

import argparse
import json
import time


def main() -> None:
    import functools

    from api.inprocess import direct_client
    from plant_sim.reproduce.engine import DaskEngine
    from plant_sim.reproduce.runner import run_task
    from plant_sim.reproduce.scenarios import make_task

    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", type=int, default=6)
    ap.add_argument("--day", type=int, default=170)
    args = ap.parse_args()
    block = ((args.day, 1),)
    tasks = [
        make_task("loop", block, mode="perfect", penetration=0.3 + 0.05 * i, p_min_kw=-155.0, c_sw_eur=0.01)
        for i in range(args.tasks)
    ]
    warm = [make_task("loop", block, mode="perfect", penetration=0.0, p_min_kw=-155.0)]
    out: dict[str, object] = {"tasks": len(tasks), "block": block}
    results = {}
    run = functools.partial(run_task, client_factory=direct_client)
    for n in (1, 2):
        with DaskEngine(n_workers=n) as eng:
            eng.map(run, warm * n)
            t0 = time.perf_counter()
            results[n] = eng.map(run, tasks)
            out[f"wall_seconds_{n}_workers"] = time.perf_counter() - t0
    out["speedup"] = out["wall_seconds_1_workers"] / out["wall_seconds_2_workers"]
    keys = ("energy_shed_kwh", "total_cost_eur", "violation_minutes")
    out["same_results"] = all(
        all(a[k] == b[k] for k in keys) for a, b in zip(results[1], results[2], strict=True)
    )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
