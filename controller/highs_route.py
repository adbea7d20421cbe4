"""Production MILP route: eq. (1)-(7) as sparse matrices built in bulk, solved by HiGHS (highspy).

Columns, in this order (G EWH groups, S PV groups, N steps; ``k`` is the step)::

    B[g, k]       binary on/off                          cost price[k] * P[g] * dt
    S_on, S_off   [0, 1] switch actions (only c_sw > 0)  cost c_sw
    x[g, k]       SoC at the end of step k [kWh]         bounds 0 .. soc_max (or the rounded bounds)
    shed[s, k]    ramp PV groups, 0 .. P_PV [kW]         cost c_shed * dt
    z[s, k]       on_off PV groups, binary (shed = P_PV z) cost c_shed * P_PV * dt
    over[k], under[k]  transformer slacks [kW]           cost PENALTY_GRID * dt
    short[g, k]   SoC shortfall of soft groups [kWh]     cost PENALTY_SOC
    tshort[g]     terminal shortfall of soft groups      cost PENALTY_TERMINAL

Rows: switching (eq. 7), SoC dynamics (eq. 2-3), soft SoC bounds (eq. 4-5 with slack), terminal
(eq. 5), transformer (eq. 1). ``rounded=True`` replaces the SoC bounds by the reachable levels of
:func:`controller.formulation.count_bounds`; ``rows_max`` / ``rows_min`` restrict eq. (1) to the steps that
can bind (the fast route's screen). Both leave the optimum unchanged.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import highspy
import numpy as np
import scipy.sparse as sp

from controller.flow import StateGraph, build_graph
from controller.formulation import (
    PENALTY_GRID_EUR_PER_KWH,
    PENALTY_SOC_EUR_PER_KWH,
    PENALTY_TERMINAL_EUR_PER_KWH,
    Prepared,
    build_result,
    soc_trajectory,
)
from controller.result import SolveResult, SolveStatus
from controller.rounding_cuts import RoundingCuts, hull_class

INF = highspy.kHighsInf


@dataclass
class _Layout:
    """Column offsets of the bulk model."""

    b: int
    son: int
    soff: int
    x: int
    shed: int
    z: int
    over: int
    under: int
    short: int
    tshort: int
    n_cols: int
    ramp_idx: np.ndarray
    onoff_idx: np.ndarray
    steps_min: np.ndarray
    steps_max: np.ndarray
    soft_idx: np.ndarray
    tsoft_idx: np.ndarray
    n_ramp_cols: int


@dataclass
class MilpModel:
    """A built model: the HiGHS LP plus its layout."""

    lp: highspy.HighsLp
    layout: _Layout
    pp: Prepared
    flow: bool = False


def build(
    pp: Prepared,
    rounded: bool = False,
    rows_max: np.ndarray | None = None,
    rows_min: np.ndarray | None = None,
    aggregate_ramp: bool = False,
    flow: bool = False,
    graph: StateGraph | None = None,
    cuts: RoundingCuts | None = None,
) -> MilpModel:
    """Build the bulk MILP of a prepared problem.

    Parameters
    ----------
    pp : prepared problem.
    rounded : use the rounded (reachable) SoC bounds instead of ``0 .. soc_max``.
    rows_max, rows_min : (N,) bool, steps at which eq. (1)'s upper / lower limit is written
        (default: every step, unless ``pp.ignore_grid``).
    aggregate_ramp : one shedding column per step for all ramp PV groups together (bounded by their summed
        forecast; exact, since every kW shed costs the same), split back pro rata to the forecasts.
    cuts : rounding cuts on eq. (1) (:mod:`controller.rounding_cuts`) to add as rows; their steps must be
        among ``rows_min`` / ``rows_max``. Valid for every integer plan, so the optimum is unchanged.
    """
    g, n = pp.g, pp.n
    all_steps = np.ones(n, dtype=bool)
    if pp.ignore_grid:
        rows_max = rows_min = np.zeros(n, dtype=bool)
    rows_max = all_steps if rows_max is None else np.asarray(rows_max, dtype=bool)
    rows_min = all_steps if rows_min is None else np.asarray(rows_min, dtype=bool)
    steps_tr = np.flatnonzero(rows_max | rows_min)
    steps_min = np.flatnonzero(rows_min)
    steps_max = np.flatnonzero(rows_max)
    ramp_idx = np.flatnonzero(~pp.pv_on_off)
    n_ramp_cols = min(ramp_idx.size, 1) if aggregate_ramp else ramp_idx.size
    onoff_idx = np.flatnonzero(pp.pv_on_off)
    soft_idx = np.flatnonzero(pp.soc_soft)
    tsoft_idx = np.flatnonzero(pp.term_soft)
    use_sw = pp.c_sw_eur > 0 and not flow
    if not flow:
        graph = None
    if flow:
        graph = build_graph(pp) if graph is None else graph
        soft_idx = tsoft_idx = np.zeros(0, dtype=np.int64)
    gn = g * n
    nb = steps_min.size
    off = 0
    lay_b = off
    off += gn
    lay_son = off
    off += gn if use_sw else 0
    lay_soff = off
    off += gn if use_sw else 0
    lay_x = off
    off += 0 if flow else gn
    lay_shed = off
    off += n_ramp_cols * nb
    lay_z = off
    off += onoff_idx.size * nb
    lay_over = off
    off += steps_max.size
    lay_under = off
    off += steps_min.size
    lay_short = off
    off += soft_idx.size * n
    lay_tshort = off
    off += tsoft_idx.size
    lay_arc = off
    off += 0 if graph is None else graph.arc_src.size
    n_cols = off
    lay = _Layout(
        lay_b, lay_son, lay_soff, lay_x, lay_shed, lay_z, lay_over, lay_under, lay_short, lay_tshort,
        n_cols, ramp_idx, onoff_idx, steps_min, steps_max, soft_idx, tsoft_idx, n_ramp_cols,
    )  # fmt: skip

    cost = np.zeros(n_cols)
    lower = np.zeros(n_cols)
    upper = np.full(n_cols, INF)
    integrality = np.zeros(n_cols, dtype=np.int32)
    dt = pp.dt_h
    # B
    if graph is None:
        cost[lay_b : lay_b + gn] = (pp.p_ewh_kw[:, None] * pp.price_eur_per_kwh[None, :] * dt).ravel()
    else:
        cost[lay_arc:n_cols] = graph.arc_cost_eur
        upper[lay_arc:n_cols] = 1.0
    upper[lay_b : lay_b + gn] = 1.0
    integrality[lay_b : lay_b + gn] = 1
    if use_sw:
        cost[lay_son : lay_son + 2 * gn] = pp.c_sw_eur
        upper[lay_son : lay_son + 2 * gn] = 1.0
    # x
    if flow:
        pass
    elif rounded:
        xlo = pp.soc0_kwh[:, None] + pp.e_step_kwh[:, None] * pp.lo[:, 1:] - pp.cum_draw_kwh[:, 1:]
        xhi = pp.soc0_kwh[:, None] + pp.e_step_kwh[:, None] * pp.hi[:, 1:] - pp.cum_draw_kwh[:, 1:]
        xhi = np.minimum(xhi, pp.soc_max_kwh[:, None])
        xlo = np.where(pp.soc_soft[:, None], xlo, np.maximum(xlo, 0.0))
        t_hard = ~pp.term_soft
        xlo[t_hard, -1] = np.maximum(xlo[t_hard, -1], pp.soc_term_kwh[t_hard])
        xlo = np.minimum(xlo, xhi)
    else:
        xlo = np.where(pp.soc_soft[:, None], -INF, 0.0) * np.ones((g, n))
        xhi = np.repeat(pp.soc_max_kwh[:, None], n, axis=1)
        if pp.n:
            t_hard = ~pp.term_soft
            xlo[t_hard, -1] = np.maximum(xlo[t_hard, -1], pp.soc_term_kwh[t_hard])
    if not flow:
        lower[lay_x : lay_x + gn] = xlo.ravel()
        upper[lay_x : lay_x + gn] = xhi.ravel()
    # shedding
    ramp_pv = pp.pv_kw[ramp_idx][:, steps_min]
    if n_ramp_cols < ramp_idx.size:
        ramp_pv = ramp_pv.sum(axis=0, keepdims=True)
    for j in range(n_ramp_cols):
        sl = slice(lay_shed + j * nb, lay_shed + (j + 1) * nb)
        cost[sl] = pp.c_shed_eur_per_kwh * dt
        upper[sl] = ramp_pv[j]
    for j, s in enumerate(onoff_idx):
        sl = slice(lay_z + j * nb, lay_z + (j + 1) * nb)
        cost[sl] = pp.c_shed_eur_per_kwh * dt * pp.pv_kw[s, steps_min]
        upper[sl] = 1.0
        integrality[sl] = 1
    cost[lay_over:lay_short] = PENALTY_GRID_EUR_PER_KWH * dt
    cost[lay_short:lay_tshort] = PENALTY_SOC_EUR_PER_KWH
    cost[lay_tshort:lay_arc] = PENALTY_TERMINAL_EUR_PER_KWH

    rows_i: list[np.ndarray] = []
    cols_i: list[np.ndarray] = []
    vals: list[np.ndarray] = []
    rlo: list[np.ndarray] = []
    rhi: list[np.ndarray] = []
    r0 = 0
    gi, ki = np.divmod(np.arange(gn), n)
    bcol = lay_b + np.arange(gn)
    # eq. (7): B[k] - B[k-1] - S_on[k] + S_off[k] = 0 (k = 0: = on_before)
    if use_sw:
        rr = r0 + np.arange(gn)
        prev = ki > 0
        rows_i += [rr, rr[prev], rr, rr]
        cols_i += [bcol, bcol[prev] - 1, lay_son + np.arange(gn), lay_soff + np.arange(gn)]
        vals += [np.ones(gn), -np.ones(prev.sum()), -np.ones(gn), np.ones(gn)]
        rhs = np.where(ki == 0, pp.on_before[gi].astype(float), 0.0)
        rlo.append(rhs)
        rhi.append(rhs)
        r0 += gn
    if graph is not None:
        # state graphs: unit flow per group (in - out = 0; the start node sends 1), B = sum of "on" arcs
        inner = graph.node_step < n
        row_of = np.full(graph.n_nodes, -1, dtype=np.int64)
        row_of[inner] = r0 + np.arange(int(inner.sum()))
        arcs = lay_arc + np.arange(graph.arc_src.size)
        into = graph.node_step[graph.arc_dst] < n
        rows_i += [row_of[graph.arc_src], row_of[graph.arc_dst[into]]]
        cols_i += [arcs, arcs[into]]
        vals += [-np.ones(arcs.size), np.ones(int(into.sum()))]
        rhs = np.where(graph.node_step[inner] == 0, -1.0, 0.0)
        rlo.append(rhs)
        rhi.append(rhs)
        r0 += int(inner.sum())
        on_arcs = np.flatnonzero(graph.arc_on)
        rr = r0 + np.arange(gn)
        rows_i += [rr, r0 + graph.arc_group[on_arcs] * n + graph.arc_step[on_arcs]]
        cols_i += [bcol, arcs[on_arcs]]
        vals += [np.ones(gn), -np.ones(on_arcs.size)]
        rlo.append(np.zeros(gn))
        rhi.append(np.zeros(gn))
        r0 += gn
    else:
        # eq. (2)-(3): x[k] - x[k-1] - e B[k] = -draw[k] (k = 0: x[0] - e B[0] = soc0 - draw[0])
        rr = r0 + np.arange(gn)
        xcol = lay_x + np.arange(gn)
        prev = ki > 0
        rows_i += [rr, rr[prev], rr]
        cols_i += [xcol, xcol[prev] - 1, bcol]
        vals += [np.ones(gn), -np.ones(prev.sum()), -pp.e_step_kwh[gi]]
        rhs = -pp.draw_kwh.ravel() + np.where(ki == 0, pp.soc0_kwh[gi], 0.0)
        rlo.append(rhs)
        rhi.append(rhs)
        r0 += gn
    # soft eq. (4): x[k] + short[k] >= 0
    for j, gg in enumerate(soft_idx):
        rr = r0 + np.arange(n)
        rows_i += [rr, rr]
        cols_i += [lay_x + gg * n + np.arange(n), lay_short + j * n + np.arange(n)]
        vals += [np.ones(n), np.ones(n)]
        rlo.append(np.zeros(n))
        rhi.append(np.full(n, INF))
        r0 += n
    # soft eq. (5): x[N-1] + tshort >= terminal
    for j, gg in enumerate(tsoft_idx):
        rows_i += [np.array([r0, r0])]
        cols_i += [np.array([lay_x + gg * n + n - 1, lay_tshort + j])]
        vals += [np.ones(2)]
        rlo.append(np.array([pp.soc_term_kwh[gg]]))
        rhi.append(np.array([INF]))
        r0 += 1
    # eq. (1): p_min - base <= sum P B + shed + under - over <= p_max - base
    if steps_tr.size:
        base = pp.p_load_kw - pp.p_pv_kw
        m = steps_tr.size
        rr = r0 + np.arange(m)
        pos = {int(k): i for i, k in enumerate(steps_tr)}
        for ig in range(g):
            rows_i.append(rr)
            cols_i.append(lay_b + ig * n + steps_tr)
            vals.append(np.full(m, pp.p_ewh_kw[ig]))
        rmin = np.array([pos[int(k)] for k in steps_min], dtype=np.int64) + r0
        rmax = np.array([pos[int(k)] for k in steps_max], dtype=np.int64) + r0
        for j in range(n_ramp_cols):
            rows_i.append(rmin)
            cols_i.append(lay_shed + j * nb + np.arange(nb))
            vals.append(np.ones(nb))
        for j, s in enumerate(onoff_idx):
            rows_i.append(rmin)
            cols_i.append(lay_z + j * nb + np.arange(nb))
            vals.append(pp.pv_kw[s, steps_min])
        rows_i += [rmin, rmax]
        cols_i += [lay_under + np.arange(steps_min.size), lay_over + np.arange(steps_max.size)]
        vals += [np.ones(steps_min.size), -np.ones(steps_max.size)]
        lo_tr = np.where(rows_min[steps_tr], pp.p_min_kw - base[steps_tr], -INF)
        hi_tr = np.where(rows_max[steps_tr], pp.p_max_kw - base[steps_tr], INF)
        rlo.append(lo_tr)
        rhi.append(hi_tr)
        r0 += m
    if cuts is not None and cuts.size:
        pos_min = np.full(n, -1, dtype=np.int64)
        pos_min[steps_min] = np.arange(nb)
        pos_max = np.full(n, -1, dtype=np.int64)
        pos_max[steps_max] = np.arange(steps_max.size)

        def cut_rows(step, pos, b_coef, slack, sign, shed_coef, lo, hi) -> None:
            """Rows ``lo <= b_coef[g] B[g, step] + sign slack + shed parts <= hi``, one per cut.

            ``b_coef`` is (G, C); ``shed_coef`` is None (no shed columns) or a function of the on/off
            group giving its (C,) coefficients (ramp shed columns then enter with 1).
            """
            nonlocal r0
            c = step.size
            if c == 0:
                return
            jj = pos[step]
            if np.any(jj < 0):
                raise ValueError("a rounding cut lies on a step whose eq. (1) row is not in the model")
            rr = r0 + np.arange(c)
            for gg in range(g):
                rows_i.append(rr)
                cols_i.append(lay_b + gg * n + step)
                vals.append(np.asarray(b_coef[gg], dtype=float))
            rows_i.append(rr)
            cols_i.append(slack + jj)
            vals.append(np.full(c, sign))
            if shed_coef is not None:
                for jr in range(n_ramp_cols):
                    rows_i.append(rr)
                    cols_i.append(lay_shed + jr * nb + jj)
                    vals.append(np.ones(c))
                for jz, s_ in enumerate(onoff_idx):
                    rows_i.append(rr)
                    cols_i.append(lay_z + jz * nb + jj)
                    vals.append(np.asarray(shed_coef(s_), dtype=float))
            rlo.append(np.asarray(lo, dtype=float))
            rhi.append(np.asarray(hi, dtype=float))
            r0 += c

        cm, cx, cs = cuts.step_min, cuts.step_max, cuts.step_shed
        # heater-count cuts: coef K + shed (ramp, on/off) + under >= rhs;  coef K - over <= rhs
        cut_rows(
            cm, pos_min, np.tile(cuts.coef_min_kw, (g, 1)), lay_under, 1.0,
            lambda s_: pp.pv_kw[s_, cm], cuts.rhs_min_kw, np.full(cm.size, INF),
        )  # fmt: skip
        cut_rows(
            cx, pos_max, np.tile(cuts.coef_max_kw, (g, 1)), lay_over, -1.0, None,
            np.full(cx.size, -INF), cuts.rhs_max_kw,
        )  # fmt: skip
        # whole-group shedding cuts: sum_g P_g B + ramp shed + under + coef * (groups off) >= rhs
        cut_rows(
            cs, pos_min, np.repeat(pp.p_ewh_kw[:, None], cs.size, axis=1), lay_under, 1.0,
            lambda _s: cuts.coef_shed_kw, cuts.rhs_shed_kw, np.full(cs.size, INF),
        )  # fmt: skip
        # two-integer cuts: coef_on K + coef_off (groups of the class off) + other shed + under >= rhs
        ch = cuts.step_hull

        in_class = hull_class(pp.pv_kw[:, ch], pp.pv_on_off, cuts.pv_hull_kw)

        def hull_coef(s_: int) -> np.ndarray:
            """Per cut: ``coef_off`` for a group of the cut's class, its forecast [kW] for any other."""
            return np.where(in_class[s_], cuts.coef_hull_off_kw, pp.pv_kw[s_, ch])

        cut_rows(
            ch, pos_min, np.tile(cuts.coef_hull_on_kw, (g, 1)), lay_under, 1.0, hull_coef,
            cuts.rhs_hull_kw, np.full(ch.size, INF),
        )  # fmt: skip
    n_rows = r0
    a = sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows_i), np.concatenate(cols_i))), shape=(n_rows, n_cols)
    )
    a.sum_duplicates()
    lp = highspy.HighsLp()
    lp.num_col_ = n_cols
    lp.num_row_ = n_rows
    lp.col_cost_ = cost
    lp.col_lower_ = lower
    lp.col_upper_ = upper
    lp.row_lower_ = np.concatenate(rlo) if rlo else np.zeros(0)
    lp.row_upper_ = np.concatenate(rhi) if rhi else np.zeros(0)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = a.indptr.astype(np.int32)
    lp.a_matrix_.index_ = a.indices.astype(np.int32)
    lp.a_matrix_.value_ = a.data
    lp.integrality_ = [highspy.HighsVarType(int(t)) for t in integrality]
    return MilpModel(lp=lp, layout=lay, pp=pp, flow=flow)


def start_vector(model: MilpModel, on: np.ndarray) -> np.ndarray:
    """Complete primal vector of the compact model for the plan ``on`` (G, N), used as MIP start.

    Every column is set consistently (switch actions, SoC, shedding, slacks), so the start is feasible;
    on_off PV groups are switched off greedily (largest first) where the plan needs shedding. (HiGHS is
    given complete starts only: partial starts proved unreliable in highspy 1.16.)
    """
    pp, lay = model.pp, model.layout
    n, g = pp.n, pp.g
    on = np.asarray(np.rint(on), dtype=float).reshape(g, n)
    x = np.zeros(lay.n_cols)
    x[lay.b : lay.b + g * n] = on.ravel()
    prev = np.concatenate([pp.on_before[:, None].astype(float), on[:, :-1]], axis=1)
    if lay.soff > lay.son:
        x[lay.son : lay.son + g * n] = np.maximum(on - prev, 0.0).ravel()
        x[lay.soff : lay.soff + g * n] = np.maximum(prev - on, 0.0).ravel()
    soc = soc_trajectory(pp, on)[:, 1:]
    if lay.shed > lay.x:
        x[lay.x : lay.x + g * n] = soc.ravel()
    for j, gg in enumerate(lay.soft_idx):
        x[lay.short + j * n : lay.short + (j + 1) * n] = np.maximum(-soc[gg], 0.0)
    for j, gg in enumerate(lay.tsoft_idx):
        x[lay.tshort + j] = max(pp.soc_term_kwh[gg] - soc[gg, -1], 0.0)
    base = pp.p_load_kw - pp.p_pv_kw + pp.p_ewh_kw @ on
    km = lay.steps_min
    nb = km.size
    shed_tot = np.zeros(n)
    if nb:
        need = np.maximum(pp.p_min_kw - base[km], 0.0)
        ramp_pv = pp.pv_kw[lay.ramp_idx][:, km]
        if lay.n_ramp_cols < lay.ramp_idx.size:
            take = np.minimum(need, ramp_pv.sum(axis=0))
            x[lay.shed : lay.shed + nb] = take
            need = need - take
        else:
            for j in range(lay.ramp_idx.size):
                take = np.minimum(need, ramp_pv[j])
                x[lay.shed + j * nb : lay.shed + (j + 1) * nb] = take
                need = need - take
        shed_tot[km] = np.maximum(pp.p_min_kw - base[km], 0.0) - need
        for c in range(nb):
            order = np.argsort(-pp.pv_kw[lay.onoff_idx, km[c]])
            for j in order:
                if need[c] <= 1e-9:
                    break
                x[lay.z + j * nb + c] = 1.0
                f = pp.pv_kw[lay.onoff_idx[j], km[c]]
                shed_tot[km[c]] += f
                need[c] -= f
        x[lay.under : lay.under + nb] = np.maximum(need, 0.0)
    p_tr = base + shed_tot
    if lay.steps_max.size:
        x[lay.over : lay.over + lay.steps_max.size] = np.maximum(p_tr[lay.steps_max] - pp.p_max_kw, 0.0)
    return x


def _status(h: highspy._core._Highs, has_sol: bool) -> tuple[SolveStatus, str]:
    ms = h.getModelStatus()
    word = h.modelStatusToString(ms)
    if ms == highspy.HighsModelStatus.kOptimal:
        return SolveStatus.OPTIMAL, word
    if ms in (highspy.HighsModelStatus.kInfeasible, highspy.HighsModelStatus.kUnboundedOrInfeasible):
        return SolveStatus.INFEASIBLE, word
    if ms in (
        highspy.HighsModelStatus.kTimeLimit,
        highspy.HighsModelStatus.kIterationLimit,
        highspy.HighsModelStatus.kSolutionLimit,
        highspy.HighsModelStatus.kInterrupt,
    ):
        return (SolveStatus.FEASIBLE if has_sol else SolveStatus.NO_SOLUTION), word
    return SolveStatus.ERROR, word


def solve_model(
    model: MilpModel,
    time_limit_s: float,
    mip_rel_gap: float,
    threads: int,
    start_on: np.ndarray | None = None,
    route: str = "highs",
    t0: float | None = None,
    use_start: bool = False,
) -> SolveResult:
    """Solve a built model with HiGHS and return the typed result.

    ``start_on`` is handed to HiGHS as a MIP start only with ``use_start=True``: with highspy 1.16 a
    start combined with presolve was seen to return a wrong "optimal" objective on small instances, so the
    routes keep their own heuristic incumbent instead (see :mod:`controller.fast_route`).
    """
    t0 = time.perf_counter() if t0 is None else t0
    pp, lay = model.pp, model.layout
    h = highspy._core._Highs()  # the private constructor does not print HiGHS's banner
    h.setOptionValue("output_flag", False)
    h.setOptionValue("time_limit", float(max(time_limit_s, 1e-3)))
    h.setOptionValue("mip_rel_gap", float(mip_rel_gap))
    h.setOptionValue("threads", int(threads))
    h.passModel(model.lp)
    if start_on is not None and not model.flow and use_start:
        sol = highspy.HighsSolution()
        sol.col_value = start_vector(model, start_on)
        sol.value_valid = True
        h.setSolution(sol)
    h.run()
    info = h.getInfo()
    has_sol = info.primal_solution_status == 2  # kSolutionStatusFeasible
    status, word = _status(h, has_sol)
    gap = float(info.mip_gap) if status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE) else float("inf")
    if not np.isfinite(gap) and status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE):
        gap = float("inf")
    seconds = time.perf_counter() - t0
    bound = float(info.mip_dual_bound) if info.mip_node_count >= 0 else float("nan")
    if not has_sol:
        return dataclasses.replace(
            build_result(pp, None, None, status, word, gap, seconds, route), objective_bound_eur=bound
        )
    x = np.asarray(h.getSolution().col_value)
    on = x[lay.b : lay.b + pp.g * pp.n].reshape(pp.g, pp.n)
    shed = np.zeros((pp.s, pp.n))
    nb = lay.steps_min.size
    if lay.n_ramp_cols < lay.ramp_idx.size:
        tot = x[lay.shed : lay.shed + nb]
        pv_r = pp.pv_kw[lay.ramp_idx][:, lay.steps_min]
        frac = np.where(pv_r.sum(axis=0) > 0, tot / np.maximum(pv_r.sum(axis=0), 1e-12), 0.0)
        shed[np.ix_(lay.ramp_idx, lay.steps_min)] = pv_r * frac[None, :]
    else:
        for j, s in enumerate(lay.ramp_idx):
            shed[s, lay.steps_min] = x[lay.shed + j * nb : lay.shed + (j + 1) * nb]
    for j, s in enumerate(lay.onoff_idx):
        zz = np.rint(x[lay.z + j * nb : lay.z + (j + 1) * nb])
        shed[s, lay.steps_min] = zz * pp.pv_kw[s, lay.steps_min]
    if status == SolveStatus.OPTIMAL and not np.isfinite(gap):
        gap = 0.0
    res = build_result(pp, np.rint(on), shed, status, word, gap, seconds, route)
    return dataclasses.replace(res, objective_bound_eur=bound)


def solve_highs(
    pp: Prepared,
    time_limit_s: float,
    mip_rel_gap: float,
    threads: int,
    start_on: np.ndarray | None = None,
) -> SolveResult:
    """Plain route: every row, raw SoC bounds, no decomposition (the reference for the fast route).

    ``start_on`` is accepted for interface symmetry but not handed to HiGHS (see :func:`solve_model`).
    """
    t0 = time.perf_counter()
    model = build(pp, rounded=False)
    return solve_model(model, time_limit_s, mip_rel_gap, threads, start_on, route="highs", t0=t0)


__all__ = ["MilpModel", "build", "soc_trajectory", "solve_highs", "solve_model", "start_vector"]
