"""Reference route: a Pyomo model that mirrors the paper's eq. (1)-(7) one-to-one, solved by HiGHS (appsi).

Slow (one Python object per variable) but readable beside the paper; the tests check that the bulk and
fast routes reach the same optimum. Symbols (paper -> model):

========================  ==========================  =========================================
paper                     model                       unit
========================  ==========================  =========================================
k in [1, N]               ``m.K`` (0 .. N-1)          step
i in I, s in S            ``m.I``, ``m.S``            EWH group, PV group
B_{i,k}                   ``m.B[i, k]``               binary
S^on, S^off               ``m.S_on``, ``m.S_off``     [0, 1]
x^SoC_{i,k}               ``m.x[i, k]``, k = 0 .. N   kWh (``x[i, k]`` at the start of step k)
P^shed_{s,k}              ``m.P_shed[s, k]``          kW
P^EWH_i                   ``pp.p_ewh_kw[i]``          kW
xi_k                      ``pp.draw_kwh[i, k]``       kWh per step
c^spot_k                  ``pp.price_eur_per_kwh[k]`` EUR/kWh
========================  ==========================  =========================================

Additions to the paper, identical in every route (see :mod:`controller.formulation`): transformer slacks
``m.p_over`` / ``m.p_under``, SoC shortfalls ``m.short`` / ``m.tshort`` for the groups that cannot meet
their limits, ``m.z`` for PV groups switched off whole (``P_shed = P_PV * z``), and the grid rows
(:class:`~controller.problem.GridLimitRow`) ``m.grid_lo[r, k]`` / ``m.grid_hi[r, k]`` on the row value
``c[r, k] + sum_i a[r, i] P_i B[i, k] + sum_s b[r, s] (P_PV[s, k] - P_shed[s, k])`` with the slacks
``m.g_over`` / ``m.g_under`` of the soft rows.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pyomo.environ as pe
from pyomo.contrib.appsi.base import TerminationCondition
from pyomo.contrib.appsi.solvers import Highs

from controller.formulation import (
    PENALTY_GRID_EUR_PER_KWH,
    PENALTY_SOC_EUR_PER_KWH,
    PENALTY_TERMINAL_EUR_PER_KWH,
    Prepared,
    build_result,
)
from controller.problem import SolverOptions
from controller.result import SolveResult, SolveStatus


def build_model(pp: Prepared) -> pe.ConcreteModel:
    """The Pyomo model of eq. (1)-(7) with the shared soft limits."""
    m = pe.ConcreteModel(name="pvdr_eq1_7")
    n, dt = pp.n, pp.dt_h
    m.K = pe.RangeSet(0, n - 1)
    m.K1 = pe.RangeSet(0, n)
    m.I = pe.RangeSet(0, pp.g - 1)
    m.S = pe.RangeSet(0, pp.s - 1) if pp.s else pe.Set(initialize=[])
    soft = [int(i) for i in np.flatnonzero(pp.soc_soft)]
    tsoft = [int(i) for i in np.flatnonzero(pp.term_soft)]
    m.B = pe.Var(m.I, m.K, domain=pe.Binary)
    m.S_on = pe.Var(m.I, m.K, bounds=(0, 1))
    m.S_off = pe.Var(m.I, m.K, bounds=(0, 1))
    m.x = pe.Var(m.I, m.K1)
    m.P_shed = pe.Var(m.S, m.K, domain=pe.NonNegativeReals)
    on_off = [int(s) for s in np.flatnonzero(pp.pv_on_off)]
    m.z = pe.Var(on_off, m.K, domain=pe.Binary)
    m.p_over = pe.Var(m.K, domain=pe.NonNegativeReals)
    m.p_under = pe.Var(m.K, domain=pe.NonNegativeReals)
    m.short = pe.Var(soft, m.K1, domain=pe.NonNegativeReals)
    m.tshort = pe.Var(tsoft, domain=pe.NonNegativeReals)
    rw = pp.rows
    m.R = pe.RangeSet(0, rw.n_rows - 1) if rw.n_rows else pe.Set(initialize=[])
    soft_rows = [int(r) for r in np.flatnonzero(rw.soft)]
    m.g_over = pe.Var(soft_rows, m.K, domain=pe.NonNegativeReals)
    m.g_under = pe.Var(soft_rows, m.K, domain=pe.NonNegativeReals)

    def objective(m: pe.ConcreteModel) -> pe.Expression:
        spot = sum(pp.price_eur_per_kwh[k] * sum(pp.p_ewh_kw[i] * m.B[i, k] for i in m.I) * dt for k in m.K)
        shed = sum(pp.c_shed_eur_per_kwh * sum(m.P_shed[s, k] for s in m.S) * dt for k in m.K)
        sw = sum(pp.c_sw_eur * sum(m.S_on[i, k] + m.S_off[i, k] for i in m.I) for k in m.K)
        slack = PENALTY_GRID_EUR_PER_KWH * dt * sum(m.p_over[k] + m.p_under[k] for k in m.K)
        slack += PENALTY_SOC_EUR_PER_KWH * sum(m.short[i, k] for i in soft for k in range(1, n + 1))
        slack += PENALTY_TERMINAL_EUR_PER_KWH * sum(m.tshort[i] for i in tsoft)
        slack += sum(
            rw.penalty_eur_per_unit_h[r] * dt * sum(m.g_over[r, k] + m.g_under[r, k] for k in m.K)
            for r in soft_rows
        )
        return spot + shed + sw + slack

    m.obj = pe.Objective(rule=objective, sense=pe.minimize)

    def p_transformer(m: pe.ConcreteModel, k: int) -> pe.Expression:
        return (
            pp.p_load_kw[k]
            - pp.p_pv_kw[k]
            + sum(m.P_shed[s, k] for s in m.S)
            + sum(pp.p_ewh_kw[i] * m.B[i, k] for i in m.I)
        )

    if not pp.ignore_grid:
        # eq. (1), softened by the transformer slacks
        m.eq1_min = pe.Constraint(m.K, rule=lambda m, k: p_transformer(m, k) + m.p_under[k] >= pp.p_min_kw)
        m.eq1_max = pe.Constraint(m.K, rule=lambda m, k: p_transformer(m, k) - m.p_over[k] <= pp.p_max_kw)

    def row_value(m: pe.ConcreteModel, r: int, k: int) -> pe.Expression:
        return (
            rw.constant[r, k]
            + sum(rw.coef_ewh_per_kw[r, i] * pp.p_ewh_kw[i] * m.B[i, k] for i in m.I)
            + sum(rw.coef_pv_per_kw[r, s] * (pp.pv_kw[s, k] - m.P_shed[s, k]) for s in m.S)
        )

    def grid_lo(m: pe.ConcreteModel, r: int, k: int) -> pe.Expression:
        if not np.isfinite(rw.lower[r]):
            return pe.Constraint.Skip
        under = m.g_under[r, k] if r in soft_rows else 0.0
        return row_value(m, r, k) + under >= rw.lower[r]

    def grid_hi(m: pe.ConcreteModel, r: int, k: int) -> pe.Expression:
        if not np.isfinite(rw.upper[r]):
            return pe.Constraint.Skip
        over = m.g_over[r, k] if r in soft_rows else 0.0
        return row_value(m, r, k) - over <= rw.upper[r]

    # grid rows (empty when pp.ignore_grid)
    m.grid_lo = pe.Constraint(m.R, m.K, rule=grid_lo)
    m.grid_hi = pe.Constraint(m.R, m.K, rule=grid_hi)
    # eq. (2): SoC dynamics
    m.eq2 = pe.Constraint(
        m.I,
        m.K,
        rule=lambda m, i, k: m.x[i, k + 1] == m.x[i, k] + pp.p_ewh_kw[i] * m.B[i, k] * dt - pp.draw_kwh[i, k],
    )
    # eq. (3): initial SoC
    m.eq3 = pe.Constraint(m.I, rule=lambda m, i: m.x[i, 0] == pp.soc0_kwh[i])

    # eq. (4): 0 <= SoC <= SoC_max (lower bound softened for groups that cannot meet it)
    def eq4_lo(m: pe.ConcreteModel, i: int, k: int) -> pe.Expression:
        if k == 0:
            return pe.Constraint.Skip
        if i in soft:
            return m.x[i, k] + m.short[i, k] >= 0
        return m.x[i, k] >= 0

    m.eq4_lo = pe.Constraint(m.I, m.K1, rule=eq4_lo)
    m.eq4_hi = pe.Constraint(
        m.I, m.K1, rule=lambda m, i, k: m.x[i, k] <= pp.soc_max_kwh[i] if k > 0 else pe.Constraint.Skip
    )

    # eq. (5): terminal SoC
    def eq5(m: pe.ConcreteModel, i: int) -> pe.Expression:
        if i in tsoft:
            return m.x[i, n] + m.tshort[i] >= pp.soc_term_kwh[i]
        return m.x[i, n] >= pp.soc_term_kwh[i]

    m.eq5 = pe.Constraint(m.I, rule=eq5)

    # eq. (6): 0 <= P_shed <= P_PV (ramp), P_shed = P_PV * z (group switched off whole)
    def eq6(m: pe.ConcreteModel, s: int, k: int) -> pe.Expression:
        if pp.pv_on_off[s]:
            return m.P_shed[s, k] == pp.pv_kw[s, k] * m.z[s, k]
        return m.P_shed[s, k] <= pp.pv_kw[s, k]

    m.eq6 = pe.Constraint(m.S, m.K, rule=eq6)
    if pp.ignore_grid:  # no_dr: PV is not part of the problem
        for s in m.S:
            for k in m.K:
                m.P_shed[s, k].fix(0.0)

    # eq. (7): B[k] = B[k-1] + S_on[k] - S_off[k], B[-1] = on_before
    def eq7(m: pe.ConcreteModel, i: int, k: int) -> pe.Expression:
        b_prev = m.B[i, k - 1] if k > 0 else float(pp.on_before[i])
        return m.B[i, k] == b_prev + m.S_on[i, k] - m.S_off[i, k]

    m.eq7 = pe.Constraint(m.I, m.K, rule=eq7)
    return m


def solve_pyomo(pp: Prepared, options: SolverOptions) -> SolveResult:
    """Build and solve the reference model."""
    t0 = time.perf_counter()
    m = build_model(pp)
    opt = Highs()
    opt.config.stream_solver = False
    opt.config.load_solution = False
    opt.config.time_limit = float(options.time_limit_s)
    opt.config.mip_gap = float(options.mip_rel_gap)
    opt.highs_options = {"threads": int(options.threads)}
    if options.mip_max_nodes is not None:
        opt.highs_options["mip_max_nodes"] = int(options.mip_max_nodes)
    res = opt.solve(m)
    tc = res.termination_condition
    has_sol = res.best_feasible_objective is not None
    if tc == TerminationCondition.optimal:
        status = SolveStatus.OPTIMAL
    elif tc in (TerminationCondition.maxTimeLimit, TerminationCondition.maxIterations):
        # maxIterations: appsi's word for HiGHS's MIP limits (the work limit ``mip_max_nodes``)
        status = SolveStatus.FEASIBLE if has_sol else SolveStatus.NO_SOLUTION
    elif tc in (TerminationCondition.infeasible, TerminationCondition.infeasibleOrUnbounded):
        status = SolveStatus.INFEASIBLE
    else:
        status = SolveStatus.ERROR
    word = str(tc.name)
    if not has_sol or status in (SolveStatus.INFEASIBLE, SolveStatus.ERROR):
        return build_result(pp, None, None, status, word, math.inf, time.perf_counter() - t0, "pyomo")
    res.solution_loader.load_vars()
    on = np.array([[pe.value(m.B[i, k]) for k in m.K] for i in m.I], dtype=float).reshape(pp.g, pp.n)
    shed = np.array([[pe.value(m.P_shed[s, k]) for k in m.K] for s in m.S], dtype=float).reshape(pp.s, pp.n)
    best, bound = res.best_feasible_objective, res.best_objective_bound
    gap = 0.0
    if bound is not None and math.isfinite(bound) and best is not None:
        gap = max(0.0, (best - bound) / max(abs(best), 1e-10))
    return build_result(pp, np.rint(on), shed, status, word, gap, time.perf_counter() - t0, "pyomo")
