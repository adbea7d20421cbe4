"""Fast exact route (the default): screen, decompose, DP where exact, tightened MILP elsewhere.

1. Rounded SoC bounds (:func:`controller.formulation.count_bounds`): every SoC limit is moved to the nearest
   level the tank can reach with a whole number of on-steps. No integer plan is lost, the LP relaxation
   gets much tighter.
2. Decomposition: drop eq. (1) and shedding. What remains separates per EWH group and each group is solved
   exactly by the DP of :mod:`controller.dp`. This is a relaxation of the full problem (shedding and the
   grid slacks cost >= 0), so if its plan already satisfies eq. (1) at every step with nothing shed, it is
   optimal for the full problem (gap 0). This covers ``no_dr``, nights, winter days and most of the MPC
   re-solves after the PV peak.
3. Without a switching penalty the rounded compact LP is exact for each group on its own, so the coupled
   MILP is built compactly with the rounding cuts of :mod:`controller.rounding_cuts` and solved first
   (HiGHS proves most of these at the root); its answer is returned (optimal, or the incumbent at its share
   of the time limit); only if it found no solution at all does step 4 follow.
4. Otherwise the coupled MILP is built with the rounded bounds and eq. (1) only at the steps where it can
   bind (:func:`controller.formulation.binding_steps`; the other rows are redundant), started from the best
   of the DP plan and the caller's start (e.g. the previous MPC plan shifted by one hour), and solved by
   HiGHS to the requested gap.

With grid rows (:class:`~controller.problem.GridLimitRow`) every step is exact as above, with these
changes: the DP plan of step 2 is optimal only when it meets eq. (1) *and* every grid row with nothing shed
(the same relaxation argument); the exact screen of :mod:`controller.row_screen` decides which sides of the
grid rows and of eq. (1) are written and where shedding can pay off (the rest is fixed at 0; the module
proves both); the ramp PV groups keep one shedding column each (the rows weigh them differently); the row
sides whose heaters share one coefficient (feeder heads) get the MIR cuts of
:func:`controller.rounding_cuts.row_rounding_cuts`. The grid rows and their cuts enter the compact MILP, the
column-generation master (their duals priced in the DP) and the pruned state-graph MILP. The rounding cuts
of eq. (1) stay on the steps where it can bind; they hold for every integer plan whatever the other rows.
Without a switching penalty the compact MILP writes every grid row in kW-equivalents
(:func:`controller.milp_model.row_scale`), and when a row weighs the heaters unequally (voltage rows) it
branches by pseudo-costs from the first node (:data:`PSEUDO_COST_OPTIONS`): both change how fast HiGHS gets
there, not the optimum. The compact MILP also branches so when a PV group is switched on and off whole
(:func:`pseudo_cost_first`), without grid rows too. The models of the switching-penalty path keep the rows in
their own unit: the scaling is measured on the compact model only (docs/benchmarks.md, "Voltage rows without
a switching penalty").
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from controller import dp
from controller.colgen import solve_colgen
from controller.flow import build_graph, prune
from controller.formulation import Prepared, binding_steps, build_result
from controller.grid_rows import has_unequal_rows, row_excess, row_values
from controller.highs_route import solve_model
from controller.milp_model import build
from controller.problem import SolverOptions
from controller.result import SolveResult, SolveStatus
from controller.rounding_cuts import rounding_cuts, row_rounding_cuts
from controller.row_screen import screen

#: Tolerance of the a-posteriori screen on eq. (1) [kW].
P_TOL_KW = 1e-7
#: Share of the time limit given to column generation before the compact MILP takes over [-].
COLGEN_SHARE = 0.5
#: Share of the time limit given to the compact MILP when there is no switching penalty [-] (the rest is
#: the column-generation path's, used only if the compact MILP found no solution at all).
COMPACT_SHARE = 0.8
#: Below this remaining time [s] the column-generation incumbent is returned without the final MILP.
MIN_MILP_S = 0.05
#: HiGHS options of the compact MILP when a grid row weighs the heaters unequally (voltage rows) or a PV group
#: is switched on and off whole: branch on pseudo-costs from the first node instead of strong branching until
#: each is reliable (docs/benchmarks.md, "Voltage rows without a switching penalty" and "Solver levers").
PSEUDO_COST_OPTIONS: dict[str, float | int | bool | str] = {"mip_pscost_minreliable": 0}


def pseudo_cost_first(pp: Prepared) -> bool:
    """Whether the compact MILP of ``pp`` branches by pseudo-costs from the first node
    (:data:`PSEUDO_COST_OPTIONS`): with voltage rows (heaters weighed unequally) or on/off PV groups."""
    return has_unequal_rows(pp.rows) or bool(np.any(pp.pv_on_off))


def _plan_ok(pp: Prepared, on: np.ndarray) -> bool:
    """Whether a plan respects every hard SoC limit (count bounds) of the problem."""
    c = np.concatenate([np.zeros((pp.g, 1)), np.cumsum(on, axis=1)], axis=1)
    return bool(np.all(c >= pp.lo) and np.all(c <= pp.hi))


def _rows_met(pp: Prepared, on: np.ndarray) -> bool:
    """Whether the plan ``on`` (G, N) meets every grid row with nothing shed (tolerance :data:`P_TOL_KW`)."""
    if not pp.rows.n_rows:
        return True
    values = row_values(pp.rows, pp.p_ewh_kw, on, pp.pv_kw, np.zeros((pp.s, pp.n)))
    over, under = row_excess(pp.rows, values)
    return bool(np.all(over <= P_TOL_KW) and np.all(under <= P_TOL_KW))


def _hard_rows_met(pp: Prepared, on: np.ndarray, shed_kw: np.ndarray) -> bool:
    """Whether a plan and its shedding meet every hard grid row (tolerance :data:`P_TOL_KW`)."""
    hard = ~pp.rows.soft
    if not hard.any():
        return True
    over, under = row_excess(pp.rows, row_values(pp.rows, pp.p_ewh_kw, on, pp.pv_kw, shed_kw))
    return bool(np.all(over[hard] <= P_TOL_KW) and np.all(under[hard] <= P_TOL_KW))


def solve_fast(pp: Prepared, options: SolverOptions) -> SolveResult:
    """Solve a prepared problem by the fast exact route (see the module docstring, also for grid rows)."""
    t0 = time.perf_counter()
    on_dp, _ = dp.solve_groups(pp)
    zero_shed = np.zeros((pp.s, pp.n))
    if pp.ignore_grid:
        return build_result(
            pp,
            on_dp,
            zero_shed,
            SolveStatus.OPTIMAL,
            "dp: separable (no_dr)",
            0.0,
            time.perf_counter() - t0,
            "fast",
        )
    p_tr = pp.p_load_kw - pp.p_pv_kw + pp.p_ewh_kw @ on_dp
    tr_ok = np.all(p_tr <= pp.p_max_kw + P_TOL_KW) and np.all(p_tr >= pp.p_min_kw - P_TOL_KW)
    if tr_ok and _rows_met(pp, on_dp):
        word = "transformer limits and grid rows" if pp.rows.n_rows else "transformer limits"
        return build_result(
            pp, on_dp, zero_shed, SolveStatus.OPTIMAL, f"dp: {word} not binding", 0.0,
            time.perf_counter() - t0, "fast",
        )  # fmt: skip
    can_max, can_min = binding_steps(pp)
    scr = screen(pp) if pp.rows.n_rows else None
    if scr is not None:
        can_max, can_min = can_max & scr.tr_max, can_min & scr.tr_min
    cuts = rounding_cuts(pp, can_max, can_min)
    rcuts = row_rounding_cuts(pp, scr.upper, scr.lower) if scr is not None else None
    aggregate = not pp.rows.n_rows
    if pp.rows.n_rows:
        # the model layout keeps eq. (1) and shedding at every step; the screen says what is written
        can_max = can_min = np.ones(pp.n, dtype=bool)
    starts = [on_dp]
    if options.mip_start_ewh_on is not None:
        prev = np.asarray(np.rint(options.mip_start_ewh_on), dtype=bool).reshape(pp.g, pp.n)
        if _plan_ok(pp, prev):
            starts.append(prev)
    if pp.c_sw_eur == 0.0:
        # without a switching penalty the rounded compact LP is exact for every group on its own, and with
        # the rounding cuts HiGHS usually proves the coupled optimum at the root; the state graph (built for
        # switching) would be large and degenerate here
        model = build(
            pp,
            rounded=True,
            rows_max=can_max,
            rows_min=can_min,
            aggregate_ramp=aggregate,
            cuts=cuts,
            screen=scr,
            row_cuts=rcuts,
            scale_rows=True,
        )
        compact = solve_model(
            model,
            options.time_limit_s * COMPACT_SHARE,
            options.mip_rel_gap,
            options.threads,
            route="fast",
            t0=t0,
            mip_max_nodes=options.mip_max_nodes,
            highs_options=PSEUDO_COST_OPTIONS if pseudo_cost_first(pp) else None,
        )
        if compact.has_solution:
            # optimal, or the incumbent at the compact share of the time limit: the rest of the limit is
            # too short for column generation plus the state graph, which would overrun the deadline
            return dataclasses.replace(
                compact, termination=f"compact milp with rounding cuts: {compact.termination}"
            )
    budget = (options.time_limit_s - (time.perf_counter() - t0)) * COLGEN_SHARE
    cg = solve_colgen(
        pp,
        can_max,
        can_min,
        starts,
        budget,
        options.mip_rel_gap,
        cuts=cuts,
        mip_max_nodes=options.mip_max_nodes,
        screen=scr,
        row_cuts=rcuts,
    )
    if cg.on is not None and cg.shed_kw is not None and not _hard_rows_met(pp, cg.on, cg.shed_kw):
        # the master softens hard rows (a relaxation): its bound holds, its plan is no solution
        cg = dataclasses.replace(cg, on=None, shed_kw=None)
    best: SolveResult | None = None
    if cg.on is not None:
        gap = (cg.upper_eur - cg.lower_eur) / max(abs(cg.upper_eur), 1e-10)
        gap = float(max(gap, 0.0))
        status = SolveStatus.OPTIMAL if gap <= options.mip_rel_gap else SolveStatus.FEASIBLE
        best = build_result(
            pp, cg.on, cg.shed_kw, status, f"colgen: {cg.iterations} pricing rounds", gap,
            time.perf_counter() - t0, "fast",
        )  # fmt: skip
        best = dataclasses.replace(best, objective_bound_eur=cg.lower_eur)
        if status == SolveStatus.OPTIMAL:
            return best
    # gap not closed by column generation: reduced-cost fixing on the state graphs, then the exact MILP
    if best is not None and options.time_limit_s - (time.perf_counter() - t0) < MIN_MILP_S:
        return best
    if best is not None and cg.extra_on_eur is not None and np.isfinite(cg.lagrangian_eur):
        graph = build_graph(pp)
        adj = graph.arc_cost_eur + np.where(
            graph.arc_on, cg.extra_on_eur[graph.arc_group, graph.arc_step], 0.0
        )
        slack = np.full(pp.g, max(cg.upper_eur - cg.lagrangian_eur, 0.0))
        graph = prune(graph, adj, slack, pp.g)
        model = build(
            pp,
            flow=True,
            graph=graph,
            rows_max=can_max,
            rows_min=can_min,
            aggregate_ramp=aggregate,
            cuts=cuts,
            screen=scr,
            row_cuts=rcuts,
        )
        label = f"pruned state graph ({graph.arc_src.size} arcs)"
    else:
        model = build(
            pp,
            rounded=True,
            rows_max=can_max,
            rows_min=can_min,
            aggregate_ramp=aggregate,
            cuts=cuts,
            screen=scr,
            row_cuts=rcuts,
        )
        label = "compact"
    remaining = options.time_limit_s - (time.perf_counter() - t0)
    if remaining < MIN_MILP_S and best is not None:
        return best
    res = solve_model(
        model,
        max(remaining, 0.01),
        options.mip_rel_gap,
        options.threads,
        route="fast",
        t0=t0,
        mip_max_nodes=options.mip_max_nodes,
    )
    if best is None:
        return res
    ub = best.objective_eur + best.slack_penalty_eur
    res_total = res.objective_eur + res.slack_penalty_eur if res.has_solution else np.inf
    pick = res if res_total < ub else best
    pick_total = min(res_total, ub)
    if res.status == SolveStatus.OPTIMAL:
        # the restricted MILP holds every plan better than ``ub``: its optimum (or ``ub``) is the optimum
        bound = min(res.objective_bound_eur, ub) if np.isfinite(res.objective_bound_eur) else pick_total
    else:
        rb = res.objective_bound_eur
        bound = max(cg.lower_eur, min(rb, ub)) if np.isfinite(rb) else cg.lower_eur
    gap = float(max((pick_total - bound) / max(abs(pick_total), 1e-10), 0.0))
    status = SolveStatus.OPTIMAL if gap <= options.mip_rel_gap else SolveStatus.FEASIBLE
    return dataclasses.replace(
        pick, status=status, mip_gap=gap, objective_bound_eur=bound,
        termination=f"{best.termination}; {label} milp: {res.termination}",
        solve_seconds=time.perf_counter() - t0,
    )  # fmt: skip
