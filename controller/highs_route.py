"""Production MILP route: the bulk model of eq. (1)-(7) (:mod:`controller.milp_model`) solved by HiGHS.

:func:`solve_model` solves any built model through :mod:`controller.highs_adapter` and turns the outcome
into the typed :class:`~controller.result.SolveResult`; :func:`solve_highs` is the plain route (every row,
raw SoC bounds), the reference for the fast route.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from controller.formulation import Prepared, build_result
from controller.highs_adapter import LinearProgram, Solver, new_solver
from controller.milp_model import MilpModel, build, plan_of, start_vector
from controller.result import SolveResult


def prepared_solver(
    lp: LinearProgram,
    time_limit_s: float,
    mip_rel_gap: float,
    threads: int,
    mip_max_nodes: int | None = None,
    highs_options: dict[str, float | int | bool | str] | None = None,
) -> Solver:
    """A HiGHS instance holding ``lp`` with the route's limits: wall clock [s] (at least 1 ms), relative
    gap [-], threads, work limit [nodes] (``None``: none) and further options (name -> value)."""
    solver = new_solver(
        time_limit=float(max(time_limit_s, 1e-3)), mip_rel_gap=float(mip_rel_gap), threads=int(threads)
    )
    if mip_max_nodes is not None:
        solver.set_option("mip_max_nodes", int(mip_max_nodes))
    for name, value in (highs_options or {}).items():
        solver.set_option(name, value)
    solver.pass_model(lp)
    return solver


def solve_model(
    model: MilpModel,
    time_limit_s: float,
    mip_rel_gap: float,
    threads: int,
    start_on: np.ndarray | None = None,
    route: str = "highs",
    t0: float | None = None,
    use_start: bool = False,
    mip_max_nodes: int | None = None,
    highs_options: dict[str, float | int | bool | str] | None = None,
) -> SolveResult:
    """Solve a built model with HiGHS and return the typed result.

    Parameters
    ----------
    model : the built model.
    time_limit_s : wall-clock limit of the HiGHS run [s] (at least 1 ms).
    mip_rel_gap : relative MIP gap at which HiGHS stops [-].
    threads : HiGHS threads.
    start_on : (G, N) plan handed to HiGHS as a complete MIP start (:func:`start_vector`), only with
        ``use_start=True`` and not for the state-graph form. The routes keep their own heuristic incumbent
        instead (see :mod:`controller.fast_route`): a start combined with presolve is not trusted with
        highspy 1.16 (a wrong "optimal" objective on small instances).
    route : the route's name in the result.
    t0 : ``time.perf_counter()`` at the start of the route (default: now); ``solve_seconds`` counts from it.
    mip_max_nodes : work limit: branch-and-bound nodes of the HiGHS run [-] (``None``: none); at the
        limit the incumbent is returned (``feasible``), independent of the machine's speed.
    highs_options : further HiGHS options of this run (name -> value), e.g. a branching rule.
    """
    t0 = time.perf_counter() if t0 is None else t0
    solver = prepared_solver(model.lp, time_limit_s, mip_rel_gap, threads, mip_max_nodes, highs_options)
    if start_on is not None and not model.flow and use_start:
        solver.set_start(start_vector(model, start_on))
    out = solver.run()
    seconds = time.perf_counter() - t0
    on, shed = plan_of(model, out.x) if out.x is not None else (None, None)
    res = build_result(model.pp, on, shed, out.status, out.termination, out.mip_gap, seconds, route)
    return dataclasses.replace(res, objective_bound_eur=out.bound)


def solve_highs(
    pp: Prepared,
    time_limit_s: float,
    mip_rel_gap: float,
    threads: int,
    start_on: np.ndarray | None = None,
    mip_max_nodes: int | None = None,
) -> SolveResult:
    """Plain route: every row, raw SoC bounds, no decomposition (the reference for the fast route).

    ``start_on`` is accepted for interface symmetry but not handed to HiGHS (see :func:`solve_model`);
    ``mip_max_nodes`` is the work limit of the one HiGHS run [nodes] (``None``: none).
    """
    t0 = time.perf_counter()
    model = build(pp, rounded=False)
    return solve_model(
        model, time_limit_s, mip_rel_gap, threads, start_on, route="highs", t0=t0, mip_max_nodes=mip_max_nodes
    )


__all__ = ["prepared_solver", "solve_highs", "solve_model"]
