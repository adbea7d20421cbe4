"""Whole-day voltage-mode solves without a switching penalty: the current model against a baseline.

The hosting-capacity searches in ``voltage`` mode plan each day at once (perfect forecast, c_sw 0, a
voltage-rise row per bus) under the reproduction's work limit of 300 branch-and-bound nodes. This benchmark
collects those problems from closed-loop runs (``pvdr simulate --mode perfect --controller-mode voltage``,
in-process) and solves the ones that took at least ``--min-seconds`` again, each twice, side by side:

- ``current``: the code as it is (grid rows in kW-equivalents, :func:`controller.milp_model.row_scale`, and
  pseudo-cost branching from the first node, :data:`controller.fast_route.PSEUDO_COST_OPTIONS`);
- ``baseline``: the rows in their own unit (p.u.) and HiGHS's default branching.

Both reach optimal or work-limited answers; the table gives the wall time and the sum of the objectives
(lower is better: an incumbent at the work limit costs more than the optimum).

    .venv/bin/python benchmarks/voltage_day_solves.py            # the defaults below; --json for JSON
    #   --run PEN:START:DAYS (repeatable; default 0.5:2015-05-25:15 and 0.7:2015-07-01:15)
    #   --min-seconds 1.0 --nodes 300
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import cpu_model, git_commit

import controller.fast_route as fast_route
import controller.milp_model as milp_model

DEFAULT_RUNS = ("0.5:2015-05-25:15", "0.7:2015-07-01:15")


def collect(
    run: str, nodes: int, mode_args: Sequence[str] = ("--controller-mode", "voltage")
) -> list[tuple[Any, Any, float]]:
    """Every fast-route solve of one closed-loop run ``PEN:START:DAYS``: ``(prepared, options, seconds)``.

    ``mode_args`` are further ``pvdr simulate`` options of the run (default: controller mode ``voltage``).
    """
    import os

    from typer.testing import CliRunner

    from pvdr.cli import app

    pen, start, days = run.split(":")
    seen: list[tuple[Any, Any, float]] = []
    solve = fast_route.solve_fast

    def recording(pp, options):
        t0 = time.perf_counter()
        out = solve(pp, options)
        seen.append((pp, options, time.perf_counter() - t0))
        return out

    os.environ["PVDR_SOLVER_MIP_MAX_NODES"] = str(nodes)
    fast_route.solve_fast = recording
    try:
        args = ["simulate", "--mode", "perfect", *mode_args, "--penetration", pen]
        args += ["--start", start, "--days", days, "--deadline-s", "60", "--json"]
        res = CliRunner().invoke(app, args)
        if res.exit_code != 0:
            raise SystemExit(f"pvdr simulate failed ({run}): {res.output[-500:]}")
    finally:
        fast_route.solve_fast = solve
    return seen


@contextlib.contextmanager
def baseline() -> Iterator[None]:
    """Rows in their own unit and HiGHS's default branching, for the ``with`` block."""
    scale, opts = milp_model.row_scale, fast_route.PSEUDO_COST_OPTIONS
    milp_model.row_scale = lambda rw: np.ones(rw.n_rows)
    fast_route.PSEUDO_COST_OPTIONS = {}
    try:
        yield
    finally:
        milp_model.row_scale, fast_route.PSEUDO_COST_OPTIONS = scale, opts


def timed_solve(pp: Any, options: Any) -> dict[str, Any]:
    """One fast-route solve: wall time [s], objective plus soft-row penalty [EUR] and status."""
    t0 = time.perf_counter()
    r = fast_route.solve_fast(pp, options)
    return {
        "seconds": time.perf_counter() - t0,
        "objective_eur": r.objective_eur + r.slack_penalty_eur,
        "status": str(r.status.value),
    }


def replay(problems: list[tuple[Any, Any, float]], nodes: int) -> dict[str, Any]:
    """Solve every problem under the current code and the baseline; times [s] and objectives [EUR]."""
    rows = []
    for pp, options, _ in problems:
        opts = dataclasses.replace(options, mip_max_nodes=nodes, time_limit_s=120.0)
        row: dict[str, Any] = {}
        for name in ("current", "baseline"):
            ctx = baseline() if name == "baseline" else contextlib.nullcontext()
            with ctx:
                row[name] = timed_solve(pp, opts)
        rows.append(row)
    out: dict[str, Any] = {"problems": rows}
    for name in ("current", "baseline"):
        out[name] = {
            "seconds": sum(r[name]["seconds"] for r in rows),
            "objective_sum_eur": sum(r[name]["objective_eur"] for r in rows),
            "optimal": sum(r[name]["status"] == "optimal" for r in rows),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="append", default=None, help="PEN:START:DAYS closed-loop run")
    ap.add_argument("--min-seconds", type=float, default=1.0, help="replay solves at least this long [s]")
    ap.add_argument("--nodes", type=int, default=300, help="work limit [branch-and-bound nodes]")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    runs = args.run or list(DEFAULT_RUNS)
    problems = []
    n_all = 0
    for run in runs:
        print(f"collecting {run} ...", file=sys.stderr, flush=True)
        got = collect(run, args.nodes)
        n_all += len(got)
        problems += [p for p in got if p[2] >= args.min_seconds]
    print(f"replaying {len(problems)} of {n_all} solves twice ...", file=sys.stderr, flush=True)
    res = replay(problems, args.nodes)
    commit = git_commit()
    cpu = cpu_model()
    res["meta"] = {
        "runs": runs,
        "nodes": args.nodes,
        "min_seconds": args.min_seconds,
        "commit": commit.strip(),
    }
    res["meta"]["cpu"] = cpu
    if args.json:
        print(json.dumps(res, indent=1))
        return
    c, b = res["current"], res["baseline"]
    print(
        f"{len(problems)} whole-day solves of {n_all} (>= {args.min_seconds:g} s), "
        f"work limit {args.nodes} nodes"
    )
    print(f"{'':10} {'wall [s]':>9} {'objectives [EUR]':>17} {'optimal':>8}")
    for name, d in (("baseline", b), ("current", c)):
        print(f"{name:10} {d['seconds']:9.1f} {d['objective_sum_eur']:17.4f} {d['optimal']:8d}")
    print(f"ratio baseline / current wall time: {b['seconds'] / max(c['seconds'], 1e-9):.2f}")
    print(f"commit {res['meta']['commit']}, {cpu}")


if __name__ == "__main__":
    main()
