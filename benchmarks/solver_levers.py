"""The reproduction's hardest whole-day solves under HiGHS option variants: what each lever costs and buys.

The slowest closed-loop runs of ``pvdr reproduce`` are whole-day plans (perfect forecast, c_sw 0) of two
kinds: ``voltage`` mode (a voltage-rise row per bus) and five on/off PV groups in the paper's mode. Each runs
under the reproduction's work limit (300 branch-and-bound nodes, docs/decisions.md #17). This benchmark
collects those solves from closed-loop runs (``pvdr simulate --mode perfect``, in-process), keeps the ones
that took at least ``--min-seconds``, and solves each again under every variant, one after the other:

- ``current``: as the reproduction solves them (relative gap 1e-4, 300 nodes, HiGHS's heuristics, pseudo-cost
  branching from the first node, :data:`controller.fast_route.PSEUDO_COST_OPTIONS`);
- ``strong_branching``: HiGHS's default branching (strong branching until a pseudo-cost has 8 observations);
- ``nodes_100``: a work limit of 100 nodes;
- ``gap_1e-3``: a relative gap of 1e-3;
- ``no_rins``: HiGHS's RINS sub-MIP heuristic off (``mip_heuristic_run_rins``);
- ``gap_1e-3_no_rins``: both.

For each variant the table gives the wall time and the sum of the objectives (planned cost plus the
penalty of any soft-row slack, EUR; lower is better) against ``current``.

    .venv/bin/python benchmarks/solver_levers.py             # the defaults below; --json for JSON
    #   --run KIND:PEN:START:DAYS (repeatable; KIND voltage or pv5; default: the four below)
    #   --min-seconds 1.0 --variants current,strong_branching,nodes_100,gap_1e-3,no_rins,gap_1e-3_no_rins
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import cpu_model, git_commit
from voltage_day_solves import collect, timed_solve

import controller.highs_route as highs_route
from plant_sim.reproduce.pipeline import MIP_MAX_NODES

#: Closed-loop runs the solves come from: three of the quick reproduction's search days per block in
#: ``voltage`` mode at 70 %, and four July days with five on/off PV groups at 70 % (the full run's slowest
#: year).
DEFAULT_RUNS = (
    "voltage:0.7:2015-05-21:3",
    "voltage:0.7:2015-06-07:3",
    "voltage:0.7:2015-09-08:3",
    "pv5:0.7:2015-07-01:4",
)
#: ``pvdr simulate`` options of each kind of run.
KIND_ARGS = {"voltage": ("--controller-mode", "voltage"), "pv5": ("--pv-groups", "5")}
#: Variant name -> (work limit [nodes], relative gap [-], further HiGHS options).
VARIANTS: dict[str, tuple[int, float, dict[str, bool | int]]] = {
    "current": (MIP_MAX_NODES, 1e-4, {}),
    "strong_branching": (MIP_MAX_NODES, 1e-4, {"mip_pscost_minreliable": 8}),
    "nodes_100": (100, 1e-4, {}),
    "gap_1e-3": (MIP_MAX_NODES, 1e-3, {}),
    "no_rins": (MIP_MAX_NODES, 1e-4, {"mip_heuristic_run_rins": False}),
    "gap_1e-3_no_rins": (MIP_MAX_NODES, 1e-3, {"mip_heuristic_run_rins": False}),
}


@contextlib.contextmanager
def highs_options(extra: dict[str, bool | int]) -> Iterator[None]:
    """Every HiGHS run of the ``with`` block gets the options ``extra`` (name -> value) on top of its own."""
    prepared = highs_route.prepared_solver

    def with_extra(*args: Any, **kwargs: Any) -> Any:
        solver = prepared(*args, **kwargs)
        for name, value in extra.items():
            solver.set_option(name, value)
        return solver

    highs_route.prepared_solver = with_extra  # type: ignore[assignment]
    try:
        yield
    finally:
        highs_route.prepared_solver = prepared  # type: ignore[assignment]


def replay(problems: list[tuple[str, Any, Any]], variants: list[str]) -> dict[str, Any]:
    """Solve every ``(run, prepared, options)`` under each variant; seconds [s] and objectives [EUR]."""
    rows: list[dict[str, Any]] = []
    for run, pp, options in problems:
        row: dict[str, Any] = {"run": run}
        for name in variants:
            nodes, gap, extra = VARIANTS[name]
            opts = dataclasses.replace(options, mip_max_nodes=nodes, mip_rel_gap=gap, time_limit_s=120.0)
            with highs_options(extra):
                row[name] = timed_solve(pp, opts)
        rows.append(row)
    out: dict[str, Any] = {"problems": rows, "variants": {}}
    for kind in [*sorted({r["run"].split(":")[0] for r in rows}), "all"]:
        sel = [r for r in rows if kind == "all" or r["run"].startswith(kind + ":")]
        out["variants"][kind] = {
            name: {
                "seconds": sum(r[name]["seconds"] for r in sel),
                "objective_sum_eur": sum(r[name]["objective_eur"] for r in sel),
                "optimal": sum(r[name]["status"] == "optimal" for r in sel),
                "solves": len(sel),
            }
            for name in variants
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="append", default=None, help="KIND:PEN:START:DAYS closed-loop run")
    ap.add_argument("--min-seconds", type=float, default=1.0, help="replay solves at least this long [s]")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated variant names")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    variants = args.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or "current" not in variants:
        raise SystemExit(f"--variants: need 'current' and names from {', '.join(VARIANTS)}; got {unknown}")
    runs = args.run or list(DEFAULT_RUNS)
    problems: list[tuple[str, Any, Any]] = []
    n_all = 0
    for run in runs:
        kind, _, rest = run.partition(":")
        if kind not in KIND_ARGS:
            raise SystemExit(f"--run {run}: KIND must be one of {', '.join(KIND_ARGS)}")
        print(f"collecting {run} ...", file=sys.stderr, flush=True)
        got = collect(rest, MIP_MAX_NODES, KIND_ARGS[kind])
        n_all += len(got)
        problems += [(run, pp, o) for pp, o, s in got if s >= args.min_seconds]
    print(f"replaying {len(problems)} of {n_all} solves x {len(variants)} ...", file=sys.stderr, flush=True)
    res = replay(problems, variants)
    res["meta"] = {
        "runs": runs,
        "min_seconds": args.min_seconds,
        "commit": git_commit().strip(),
        "cpu": cpu_model(),
    }
    if args.json:
        print(json.dumps(res, indent=1))
        return
    for kind, table in res["variants"].items():
        base = table["current"]
        print(f"\n{kind}: {base['solves']} whole-day solves of >= {args.min_seconds:g} s")
        head = f"{'variant':18} {'wall [s]':>9} {'ratio':>6} {'objectives [EUR]':>17} {'change':>8}"
        print(f"{head} {'optimal':>8}")
        for name, d in table.items():
            ratio = d["seconds"] / max(base["seconds"], 1e-9)
            change = (d["objective_sum_eur"] - base["objective_sum_eur"]) / max(
                abs(base["objective_sum_eur"]), 1e-9
            )
            print(
                f"{name:18} {d['seconds']:9.1f} {ratio:6.2f} {d['objective_sum_eur']:17.4f} "
                f"{change:+8.3%} {d['optimal']:8d}"
            )
    print(f"\ncommit {res['meta']['commit']}, {res['meta']['cpu']}")


if __name__ == "__main__":
    main()
