"""Column generation (Dantzig-Wolfe) for coupled problems: exact DP pricing, a proven lower bound.

The master problem chooses one plan (column) per EWH group; only eq. (1) at the steps where it can bind,
and the grid rows of :class:`~controller.problem.GridLimitRow` at every step, couple the groups. Its LP
relaxation equals the LP of the state-graph formulation (:mod:`controller.flow`), i.e. the convex hull of
each group's plans, far tighter than the compact form when switching is penalised. New plans are priced by
the exact DP of :mod:`controller.dp` with the coupling duals as extra step costs, so the Lagrangian bound
``LP + sum_g min(0, reduced cost_g)`` is a valid lower bound on the MILP optimum at every iteration.
Integer plans come from solving the master over the generated columns as a small MIP (price-and-branch);
the gap to the bound is proven.

With grid rows the ramp PV groups get one shedding column each per step (the rows weigh them differently),
each grid row and step is a master row (with over / under slacks when soft), and its dual enters the
pricing as ``-coef_ewh[r, g] * P[g] * dual[r, k]`` on being on. The exact screen of
:mod:`controller.row_screen` (``screen``) keeps only the sides of eq. (1) and the grid rows that can bind and
the shedding that can pay off; without one, every step is in the master. The MIR cuts on grid-row sides
(``row_cuts``) are master rows like the rounding cuts of eq. (1).
Hard rows get slacks in the master too, at :data:`HARD_ROW_PENALTY_EUR_PER_UNIT_H`, so the master LP always
has a solution; that softened master is a relaxation, so its bound stays valid, but an incumbent that uses
such a slack is no solution of the problem (the caller checks the hard rows).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from controller import dp
from controller.formulation import (
    PENALTY_GRID_EUR_PER_KWH,
    PENALTY_SOC_EUR_PER_KWH,
    PENALTY_TERMINAL_EUR_PER_KWH,
    Prepared,
    binding_steps,
    soc_trajectory,
)
from controller.highs_adapter import INF, LinearProgram, new_solver
from controller.rounding_cuts import RoundingCuts, RowCuts, rounding_cuts
from controller.row_screen import Screen, full_screen

#: Penalty of a hard grid row's slack in the column-generation master [EUR per row unit and hour].
HARD_ROW_PENALTY_EUR_PER_UNIT_H = 1e6


@dataclass
class ColgenOutcome:
    """Result of :func:`solve_colgen`.

    Attributes
    ----------
    on : (G, N) bool best integer plan found (None if none).
    shed_kw : (S, N) its shedding [kW].
    upper_eur : its objective incl. penalties as priced by the master [EUR].
    lower_eur : proven lower bound [EUR].
    iterations : pricing rounds.
    lagrangian_eur, extra_on_eur : Lagrangian bound of the last pricing round and the coupling duals as
        (G, N) extra cost of being on [EUR] (for reduced-cost fixing, :func:`controller.flow.prune`).
    """

    on: np.ndarray | None
    shed_kw: np.ndarray | None
    upper_eur: float
    lower_eur: float
    iterations: int
    lagrangian_eur: float = -np.inf
    extra_on_eur: np.ndarray | None = None


def _plan_costs(pp: Prepared, on: np.ndarray) -> np.ndarray:
    """Cost of each group's plan on its own (spot + switching + soft SoC), (G,) [EUR]."""
    on = np.asarray(on, dtype=bool)
    spot = (pp.p_ewh_kw[:, None] * pp.price_eur_per_kwh[None, :] * pp.dt_h * on).sum(axis=1)
    prev = np.concatenate([pp.on_before[:, None], on[:, :-1]], axis=1)
    sw = pp.c_sw_eur * (on != prev).sum(axis=1)
    soc = soc_trajectory(pp, on)
    soft = np.where(pp.soc_soft, PENALTY_SOC_EUR_PER_KWH * np.maximum(-soc[:, 1:], 0.0).sum(axis=1), 0.0)
    term = np.where(
        pp.term_soft, PENALTY_TERMINAL_EUR_PER_KWH * np.maximum(pp.soc_term_kwh - soc[:, -1], 0.0), 0.0
    )
    return spot + sw + soft + term


def solve_colgen(
    pp: Prepared,
    steps_max: np.ndarray,
    steps_min: np.ndarray,
    starts: list[np.ndarray],
    time_limit_s: float,
    mip_rel_gap: float,
    max_rounds: int = 200,
    cuts: RoundingCuts | None = None,
    mip_max_nodes: int | None = None,
    screen: Screen | None = None,
    row_cuts: RowCuts | None = None,
) -> ColgenOutcome:
    """Column generation with DP pricing, then the master MIP over the generated columns.

    Parameters
    ----------
    pp : prepared problem (not ``ignore_grid``).
    steps_max, steps_min : (N,) bool steps at which eq. (1)'s upper / lower limit can bind (every step
        with grid rows; ``ValueError`` otherwise).
    starts : initial plans (G, N) (e.g. the separable DP optimum and heuristic plans).
    time_limit_s : wall-clock budget [s]: pricing stops at 70 % of it, the master MIP gets the rest.
    mip_rel_gap : target relative gap [-].
    max_rounds : pricing rounds at most [-] (the work limit of the pricing loop).
    mip_max_nodes : work limit of the master MIP [branch-and-bound nodes] (``None``: none).
    cuts : the rounding cuts of ``(pp, steps_max, steps_min)`` when the caller has them already
        (computed here otherwise).
    screen : the exact screen of :mod:`controller.row_screen` (grid rows only): only the sides of eq. (1)
        and the grid rows that can bind enter the master, shedding only where it can pay off.
    row_cuts : MIR cuts on grid-row sides (:func:`controller.rounding_cuts.row_rounding_cuts`), master rows
        like the rounding cuts (their duals priced in the DP).
    """
    t0 = time.perf_counter()
    g, n, dt = pp.g, pp.n, pp.dt_h
    rw = pp.rows
    scr = screen if screen is not None else (full_screen(pp) if rw.n_rows else None)
    if rw.n_rows and screen is None and (not np.all(steps_min) or not np.all(steps_max)):
        raise ValueError("with grid rows, eq. (1) must be in the master at every step (or pass a screen)")
    if scr is not None:
        steps_min = np.asarray(steps_min, dtype=bool) & scr.tr_min
        steps_max = np.asarray(steps_max, dtype=bool) & scr.tr_max
    km = np.flatnonzero(steps_min)
    kx = np.flatnonzero(steps_max)
    base = pp.p_load_kw - pp.p_pv_kw
    ramp = np.flatnonzero(~pp.pv_on_off)
    onoff = np.flatnonzero(pp.pv_on_off)
    # rows: G convexity, |km| min rows, |kx| max rows, the rounding cuts (equal powers only), grid rows
    r_min0 = g
    r_max0 = g + km.size
    r_cut0 = r_max0 + kx.size
    if cuts is None:
        # the cuts stay on the steps where eq. (1) can bind
        cuts = rounding_cuts(pp, *binding_steps(pp)) if rw.n_rows else rounding_cuts(pp, steps_max, steps_min)
    cm, cx = cuts.step_min.size, cuts.step_max.size
    r_grid0 = r_cut0 + cm + cx
    # grid rows: one per row and step with a side that can bind (every step without a screen)
    g_on = scr.grid if scr is not None else np.zeros((0, n), dtype=bool)
    g_r, g_k = np.nonzero(g_on)
    gidx = np.full((rw.n_rows, n), -1, dtype=np.int64)
    gidx[g_r, g_k] = r_grid0 + np.arange(g_r.size)
    # MIR cuts on the grid-row sides whose heaters share one coefficient (feeder heads)
    rc = row_cuts if row_cuts is not None and rw.n_rows else None
    r_rc0 = r_grid0 + g_r.size
    n_rc = rc.size if rc is not None else 0
    n_rows = r_rc0 + n_rc
    rc_e = (
        np.maximum(np.where(rc.upper_side[:, None], 1.0, -1.0) * rw.coef_pv_per_kw[rc.row], 0.0)
        if rc is not None
        else np.zeros((0, pp.s))
    )  # (C, S) shedding coefficient of each cut
    rc_at: dict[int, list[int]] = {}  # step -> cut indices
    if rc is not None:
        for c_i, k_c in enumerate(rc.step.tolist()):
            rc_at.setdefault(k_c, []).append(c_i)
    grid_base = rw.constant + rw.coef_pv_per_kw @ pp.pv_kw  # (R, N) row value with nothing on, nothing shed
    g_lo: np.ndarray = np.zeros(0)
    g_hi: np.ndarray = np.zeros(0)
    if scr is not None:
        g_lo = np.where(scr.lower, rw.lower[:, None] - grid_base, -INF)[g_r, g_k]
        g_hi = np.where(scr.upper, rw.upper[:, None] - grid_base, INF)[g_r, g_k]
    row_lo = np.concatenate(
        [
            np.ones(g), pp.p_min_kw - base[km], np.full(kx.size, -INF), cuts.rhs_min_kw, np.full(cx, -INF),
            g_lo, rc.rhs if rc is not None else np.zeros(0),
        ]
    )  # fmt: skip
    row_hi = np.concatenate(
        [
            np.ones(g), np.full(km.size, INF), pp.p_max_kw - base[kx], np.full(cm, INF), cuts.rhs_max_kw,
            g_hi, np.full(n_rc, INF),
        ]
    )  # fmt: skip

    def grid_entries(
        k: int, coef_per_row: np.ndarray, s_: int = -1, scale: float = 1.0
    ) -> tuple[list[int], list[float]]:
        """Entries of a column with (R,) coefficients ``coef_per_row`` in the grid rows of step ``k``; with a
        PV group ``s_`` also its shedding (times ``scale``) in the row cuts of the step."""
        nz = np.flatnonzero((coef_per_row != 0.0) & (gidx[:, k] >= 0))
        rows_, vals_ = gidx[nz, k].tolist(), coef_per_row[nz].tolist()
        for c_i in rc_at.get(k, []) if s_ >= 0 else []:
            if rc_e[c_i, s_] > 0.0:
                rows_.append(r_rc0 + c_i)
                vals_.append(float(rc_e[c_i, s_]) * scale)
        return rows_, vals_

    cut_min_row = {int(k): r_cut0 + c for c, k in enumerate(cuts.step_min)}
    cut_max_row = {int(k): r_cut0 + cm + c for c, k in enumerate(cuts.step_max)}
    # on-state coefficient of every cut row, and the step it belongs to
    cut_rows = np.arange(r_cut0, r_grid0)
    cut_steps = np.concatenate([cuts.step_min, cuts.step_max]).astype(int)
    cut_coef = np.concatenate([cuts.coef_min_kw, cuts.coef_max_kw])
    h = new_solver(threads=1)
    h.pass_model(LinearProgram.of_rows(row_lo, row_hi))
    pos_min = {int(k): r_min0 + i for i, k in enumerate(km)}
    pos_max = {int(k): r_max0 + i for i, k in enumerate(kx)}
    # shedding (ramp, aggregated), on_off binaries, grid slacks
    aux_cost: list[float] = []
    aux_up: list[float] = []
    aux_cols: list[tuple[list[int], list[float]]] = []

    def tr_rows(k: int) -> list[int]:
        """Eq. (1) rows and lower-limit cut of step ``k`` that shedding enters."""
        out = [pos_min[k]] if k in pos_min else []
        out += [pos_max[k]] if k in pos_max else []
        return out + ([cut_min_row[k]] if k in cut_min_row else [])

    # (column, step, ramp groups it sheds): all ramp groups together at the eq. (1) steps, or one each at
    # the steps of the screen with grid rows
    ramp_cols: list[tuple[int, int, np.ndarray]] = []
    shed_at = (
        [(np.array([s_]), np.flatnonzero(scr.shed[s_])) for s_ in ramp]
        if scr is not None
        else ([(ramp, km)] if ramp.size else [])
    )
    for rs, steps in shed_at:
        for k in steps.tolist():
            rows = tr_rows(k)
            ramp_cols.append((len(aux_cost), k, rs))
            aux_cost.append(pp.c_shed_eur_per_kwh * dt)
            aux_up.append(float(pp.pv_kw[rs, k].sum()))
            g_rows, g_vals = (
                grid_entries(k, -rw.coef_pv_per_kw[:, rs[0]], int(rs[0])) if rw.n_rows else ([], [])
            )
            aux_cols.append((rows + g_rows, [1.0] * len(rows) + g_vals))
    for i, k_min in enumerate(km.tolist()):
        cut = [cut_min_row[k_min]] if k_min in cut_min_row else []
        aux_cost.append(PENALTY_GRID_EUR_PER_KWH * dt)  # under
        aux_up.append(INF)
        aux_cols.append(([r_min0 + i, *cut], [1.0] * (1 + len(cut))))
    z_index: list[tuple[int, int, int]] = []
    for s in onoff:
        for k in (np.flatnonzero(scr.shed[s]) if scr is not None else km).tolist():
            rows = tr_rows(k)
            z_index.append((len(aux_cost), int(s), k))
            aux_cost.append(pp.c_shed_eur_per_kwh * dt * float(pp.pv_kw[s, k]))
            aux_up.append(1.0)
            g_rows, g_vals = grid_entries(
                k, -rw.coef_pv_per_kw[:, s] * pp.pv_kw[s, k], int(s), float(pp.pv_kw[s, k])
            )
            aux_cols.append((rows + g_rows, [float(pp.pv_kw[s, k])] * len(rows) + g_vals))
    for j, k_max in enumerate(kx.tolist()):
        cut = [cut_max_row[k_max]] if k_max in cut_max_row else []
        aux_cost.append(PENALTY_GRID_EUR_PER_KWH * dt)  # over
        aux_up.append(INF)
        aux_cols.append(([r_max0 + j, *cut], [-1.0] * (1 + len(cut))))
    sides = (scr.upper, scr.lower) if scr is not None else (np.zeros((0, n), bool), np.zeros((0, n), bool))
    for ir in range(sides[0].shape[0]):
        pen = float(rw.penalty_eur_per_unit_h[ir]) if rw.soft[ir] else HARD_ROW_PENALTY_EUR_PER_UNIT_H
        for side, sign in ((sides[0][ir], -1.0), (sides[1][ir], 1.0)):  # over, under slack of the row
            for step in np.flatnonzero(side).tolist():
                aux_cost.append(pen * dt)
                aux_up.append(INF)
                cut_r = [
                    r_rc0 + c_i
                    for c_i in rc_at.get(step, [])
                    if rc is not None and rc.row[c_i] == ir and bool(rc.upper_side[c_i]) == (sign < 0)
                ]
                aux_cols.append(([int(gidx[ir, step]), *cut_r], [sign] + [1.0] * len(cut_r)))
    rc_mem = rc.members[rc.row] if rc is not None else np.zeros((0, g), dtype=bool)  # (C, G)
    rc_step = rc.step if rc is not None else np.zeros(0, dtype=int)
    rc_coef = rc.coef_kw if rc is not None else np.zeros(0)
    ewh_grid = rw.coef_ewh_per_kw * pp.p_ewh_kw[None, :]  # (R, G) grid-row coefficient of being on [unit]

    def add_cols(costs: list[float], ups: list[float], cols: list[tuple[list[int], list[float]]]) -> None:
        """Append columns of (k,) costs [EUR] and upper bounds, each with its (rows, values) entries."""
        start = np.cumsum([0] + [len(r) for r, _v in cols])
        idx = [i for r, _v in cols for i in r]
        val = [x for _r, v in cols for x in v]
        a = sp.csc_matrix(
            (np.asarray(val, dtype=float), np.asarray(idx, dtype=np.int32), start), shape=(n_rows, len(cols))
        )
        h.add_cols(np.asarray(costs, dtype=float), np.zeros(len(costs)), np.asarray(ups, dtype=float), a)

    add_cols(aux_cost, aux_up, aux_cols)
    n_aux = len(aux_cost)
    plans: list[tuple[int, np.ndarray]] = []
    seen: set[tuple[int, bytes]] = set()

    def add_plans(group_idx: np.ndarray, on: np.ndarray, cost: np.ndarray) -> int:
        """Add each group's new plan as a master column (entries in ascending row order); returns how many
        were new."""
        cs: list[float] = []
        rows_l: list[np.ndarray] = []
        vals_l: list[np.ndarray] = []
        for gg, b, c in zip(group_idx, on, cost, strict=True):
            key = (int(gg), np.packbits(b).tobytes())
            if key in seen:
                continue
            seen.add(key)
            p_kw = float(pp.p_ewh_kw[gg])
            i_on = np.flatnonzero(b[km])
            j_on = np.flatnonzero(b[kx])
            on_cut = b[cut_steps]
            parts_r = [np.array([int(gg)]), r_min0 + i_on, r_max0 + j_on, cut_rows[on_cut]]
            parts_v = [np.ones(1), np.full(i_on.size, p_kw), np.full(j_on.size, p_kw), cut_coef[on_cut]]
            if rw.n_rows:
                gi = gidx[:, b]  # (R, steps on)
                keep = (gi >= 0) & (ewh_grid[:, gg] != 0.0)[:, None]
                parts_r.append(gi[keep])
                parts_v.append(np.broadcast_to(ewh_grid[:, gg][:, None], gi.shape)[keep])
            if n_rc:
                hit = np.flatnonzero(rc_mem[:, gg] & b[rc_step])
                parts_r.append(r_rc0 + hit)
                parts_v.append(rc_coef[hit])
            cs.append(float(c))
            rows_l.append(np.concatenate(parts_r))
            vals_l.append(np.concatenate(parts_v))
            plans.append((int(gg), b.copy()))
        if cs:
            start = np.concatenate([[0], np.cumsum([r.size for r in rows_l])])
            a = sp.csc_matrix(
                (np.concatenate(vals_l), np.concatenate(rows_l).astype(np.int32), start),
                shape=(n_rows, len(cs)),
            )
            # no upper bound: <= 1 is implied by the convexity row; an explicit bound would distort the duals
            h.add_cols(np.asarray(cs, dtype=float), np.zeros(len(cs)), np.full(len(cs), INF), a)
        return len(cs)

    for st in starts:
        st = np.asarray(st, dtype=bool)
        add_plans(np.arange(g), st, _plan_costs(pp, st))
    lower = -np.inf
    last_l = -np.inf
    last_extra = None
    rounds = 0
    lp_obj = np.inf
    while rounds < max_rounds and time.perf_counter() - t0 < 0.7 * time_limit_s:
        rounds += 1
        lp_out = h.run()
        lp_obj = lp_out.objective
        y = lp_out.row_dual
        mu = y[:g]
        extra_on = np.zeros((g, n))
        extra_on[:, km] -= pp.p_ewh_kw[:, None] * y[r_min0:r_max0][None, :]
        extra_on[:, kx] -= pp.p_ewh_kw[:, None] * y[r_max0:r_cut0][None, :]
        # numpy's stubs reject a (slice, array) index for ufunc.at, which numpy accepts
        np.subtract.at(extra_on, (slice(None), cut_steps), (cut_coef * y[r_cut0:r_grid0])[None, :])  # type: ignore[arg-type]
        if rw.n_rows:
            y_grid = np.zeros((rw.n_rows, n))
            y_grid[g_r, g_k] = y[r_grid0:r_rc0]
            extra_on -= ewh_grid.T @ y_grid
            if n_rc:
                # cut c adds coef_c to group g's on-cost at step_c for its member groups
                contrib = rc_mem * (rc_coef * y[r_rc0:])[:, None]  # (C, G)
                np.subtract.at(extra_on.T, rc_step, contrib)
        extra = np.stack([np.zeros((g, n)), extra_on], axis=2)
        on_new, c_red = dp.solve_groups(pp, extra)
        rc = c_red - mu
        last_l = lp_obj + float(np.minimum(rc, 0.0).sum())
        last_extra = extra_on
        lower = max(lower, last_l)
        neg = rc < -1e-9 * max(1.0, abs(lp_obj))
        if not neg.any() or (lp_obj - lower) <= 0.1 * mip_rel_gap * max(abs(lp_obj), 1e-9):
            break
        idx = np.flatnonzero(neg)
        true_cost = _plan_costs(pp, on_new)[idx]
        if add_plans(idx, on_new[idx], true_cost) == 0:
            break
    # master MIP over the generated columns, on a fresh instance (highs_adapter rule 6)
    integer = np.arange(n_aux, h.n_col, dtype=np.int32)
    z_cols = np.array([c for c, _s, _k in z_index], dtype=np.int32)
    limits: dict[str, float | int] = {} if mip_max_nodes is None else {"mip_max_nodes": int(mip_max_nodes)}
    mip = h.as_mip(
        np.concatenate([integer, z_cols]),
        threads=1,
        mip_rel_gap=float(mip_rel_gap),
        time_limit=float(max(time_limit_s - (time.perf_counter() - t0), 0.05)),
        **limits,
    )
    out = mip.run()
    if out.x is None:
        return ColgenOutcome(None, None, np.inf, lower, rounds, last_l, last_extra)
    x = out.x
    on = np.zeros((g, n), dtype=bool)
    for i_plan, (ig, b) in enumerate(plans):
        if x[n_aux + i_plan] > 0.5:
            on[ig] = b
    shed = np.zeros((pp.s, n))
    for col, step, rs in ramp_cols:
        tot = pp.pv_kw[rs, step].sum()
        frac = x[col] / tot if tot > 0 else 0.0
        shed[rs, step] = pp.pv_kw[rs, step] * min(max(frac, 0.0), 1.0)
    for col, s_, step in z_index:
        shed[s_, step] = pp.pv_kw[s_, step] * float(np.rint(x[col]))
    return ColgenOutcome(on, shed, out.objective, lower, rounds, last_l, last_extra)
