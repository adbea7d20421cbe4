"""The bulk MILP of eq. (1)-(7) as sparse arrays: its columns, its rows, and plans in and out of it.

Columns, in this order (G EWH groups, S PV groups, N steps; ``k`` is the step)::

    B[g, k]       binary on/off                          cost price[k] * P[g] * dt
    S_on, S_off   [0, 1] switch actions (only c_sw > 0)  cost c_sw
    x[g, k]       SoC at the end of step k [kWh]         bounds 0 .. soc_max (or the rounded bounds)
    shed[s, k]    ramp PV groups, 0 .. P_PV [kW]         cost c_shed * dt
    z[s, k]       on_off PV groups, binary (shed = P_PV z) cost c_shed * P_PV * dt
    over[k], under[k]  transformer slacks [kW]           cost PENALTY_GRID * dt
    short[g, k]   SoC shortfall of soft groups [kWh]     cost PENALTY_SOC
    tshort[g]     terminal shortfall of soft groups      cost PENALTY_TERMINAL
    arc           state-graph arcs (``flow=True`` only; then no S_on, S_off, x, short, tshort)
    rover, runder grid-row slacks, per soft row and step   cost penalty of the row * dt
                  (only for a finite upper / lower limit)

Rows, in this order: switching (eq. 7) or the state graphs, SoC dynamics (eq. 2-3), soft SoC bounds
(eq. 4-5 with slack), transformer (eq. 1), rounding cuts, grid rows (one per row and step, see
:mod:`controller.grid_rows`). Without grid rows the last column and row blocks are empty, and the model
is the one of eq. (1)-(7) alone. With grid rows the shedding columns must be per PV group and cover every
step (``aggregate_ramp=False``, ``rows_min`` every step), since the rows weigh the groups differently.
``rounded=True`` replaces the SoC bounds by the reachable levels of
:func:`controller.formulation.count_bounds`; ``rows_max`` / ``rows_min`` restrict eq. (1) to the steps that
can bind (the fast route's screen); with grid rows ``screen`` (:mod:`controller.row_screen`) writes only
the sides of eq. (1) and of the grid rows that can bind and fixes the shedding it rules out at 0, and
``row_cuts`` adds MIR cuts on grid-row sides. All of them leave the optimum unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from controller.flow import StateGraph, build_graph
from controller.formulation import (
    PENALTY_GRID_EUR_PER_KWH,
    PENALTY_SOC_EUR_PER_KWH,
    PENALTY_TERMINAL_EUR_PER_KWH,
    Prepared,
    soc_trajectory,
)
from controller.grid_rows import RowArrays, row_excess, row_values
from controller.highs_adapter import INF, LinearProgram
from controller.rounding_cuts import RoundingCuts, RowCuts, hull_class
from controller.row_screen import Screen


@dataclass
class Layout:
    """Column offsets of the bulk model, and the steps its eq. (1) rows cover.

    Attributes
    ----------
    b, son, soff, x, shed, z, over, under, short, tshort, arc : first column of each block (see the
        module docstring); a block is empty when the next one starts at the same column.
    n_cols : number of columns.
    rslack : first column of the grid-row slack block (``== n_cols`` when it is empty).
    row_over, row_under : (R,) first column of each grid row's N over / under slacks, -1 where the row has
        none (hard row, or an infinite limit).
    ramp_idx, onoff_idx : ramp and on_off PV groups.
    steps_min, steps_max : steps with eq. (1)'s lower / upper limit (shed and ``under`` columns are per
        ``steps_min`` step, ``over`` columns per ``steps_max`` step).
    soft_idx, tsoft_idx : EWH groups with a soft SoC / terminal bound (with ``short`` / ``tshort``).
    n_ramp_cols : shed columns per step (1 when the ramp groups are aggregated).
    rows_min, rows_max : (N,) bool masks of ``steps_min`` / ``steps_max``.
    """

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
    arc: int
    n_cols: int
    ramp_idx: np.ndarray
    onoff_idx: np.ndarray
    steps_min: np.ndarray
    steps_max: np.ndarray
    soft_idx: np.ndarray
    tsoft_idx: np.ndarray
    n_ramp_cols: int
    rows_min: np.ndarray
    rows_max: np.ndarray
    rslack: int = 0
    row_over: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    row_under: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


@dataclass
class MilpModel:
    """A built model: the arrays handed to the solver plus their layout."""

    lp: LinearProgram
    layout: Layout
    pp: Prepared
    flow: bool = False


def layout(
    pp: Prepared,
    rows_max: np.ndarray | None,
    rows_min: np.ndarray | None,
    aggregate_ramp: bool,
    graph: StateGraph | None,
) -> Layout:
    """Column blocks of the model of ``pp``; ``graph`` given means the state-graph form (``flow``).

    Raises ``ValueError`` when ``pp`` has grid rows and the shedding would be aggregated or screened.
    """
    g, n = pp.g, pp.n
    flow = graph is not None
    if pp.ignore_grid:
        rows_max = rows_min = np.zeros(n, dtype=bool)
    rows_max = np.ones(n, dtype=bool) if rows_max is None else np.asarray(rows_max, dtype=bool)
    rows_min = np.ones(n, dtype=bool) if rows_min is None else np.asarray(rows_min, dtype=bool)
    steps_min, steps_max = np.flatnonzero(rows_min), np.flatnonzero(rows_max)
    rw = pp.rows
    if rw.n_rows and (steps_min.size < n or (aggregate_ramp and (~pp.pv_on_off).sum() > 1)):
        raise ValueError("grid rows need one shedding column per PV group at every step")
    ramp_idx = np.flatnonzero(~pp.pv_on_off)
    n_ramp_cols = min(ramp_idx.size, 1) if aggregate_ramp else ramp_idx.size
    onoff_idx = np.flatnonzero(pp.pv_on_off)
    soft_idx = np.zeros(0, dtype=np.int64) if flow else np.flatnonzero(pp.soc_soft)
    tsoft_idx = np.zeros(0, dtype=np.int64) if flow else np.flatnonzero(pp.term_soft)
    gn, nb = g * n, steps_min.size
    n_sw = 0 if flow or pp.c_sw_eur <= 0 else gn
    sizes = [
        gn, n_sw, n_sw, 0 if flow else gn, n_ramp_cols * nb, onoff_idx.size * nb, steps_max.size, nb,
        soft_idx.size * n, tsoft_idx.size, 0 if graph is None else graph.arc_src.size,
    ]  # fmt: skip
    b, son, soff, x, shed, z, over, under, short, tshort, arc, rslack = (
        int(o) for o in np.cumsum([0, *sizes])
    )
    has_over = rw.soft & np.isfinite(rw.upper)
    has_under = rw.soft & np.isfinite(rw.lower)
    starts = rslack + n * np.cumsum(np.ravel(np.column_stack([has_over, has_under]))) - n
    row_over = np.where(has_over, starts[0::2], -1).astype(np.int64)
    row_under = np.where(has_under, starts[1::2], -1).astype(np.int64)
    n_cols = rslack + n * int(has_over.sum() + has_under.sum())
    return Layout(
        b, son, soff, x, shed, z, over, under, short, tshort, arc, n_cols, ramp_idx, onoff_idx, steps_min,
        steps_max, soft_idx, tsoft_idx, n_ramp_cols, rows_min, rows_max, rslack, row_over, row_under,
    )  # fmt: skip


@dataclass
class _Columns:
    """Costs [EUR per unit], bounds and integrality of every column, (n_cols,) each."""

    cost: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    integer: np.ndarray

    @classmethod
    def empty(cls, n_cols: int) -> _Columns:
        """Continuous columns ``x >= 0`` of cost 0."""
        return cls(np.zeros(n_cols), np.zeros(n_cols), np.full(n_cols, INF), np.zeros(n_cols, dtype=bool))


def _soc_bounds(pp: Prepared, rounded: bool) -> tuple[np.ndarray, np.ndarray]:
    """(G, N) bounds of ``x`` [kWh]: ``0 .. soc_max`` (``-INF`` below for soft groups) with the hard terminal
    minimum, or with ``rounded`` the reachable levels of the count bounds."""
    g, n = pp.g, pp.n
    t_hard = ~pp.term_soft
    if rounded:
        xlo = pp.soc0_kwh[:, None] + pp.e_step_kwh[:, None] * pp.lo[:, 1:] - pp.cum_draw_kwh[:, 1:]
        xhi = pp.soc0_kwh[:, None] + pp.e_step_kwh[:, None] * pp.hi[:, 1:] - pp.cum_draw_kwh[:, 1:]
        xhi = np.minimum(xhi, pp.soc_max_kwh[:, None])
        xlo = np.where(pp.soc_soft[:, None], xlo, np.maximum(xlo, 0.0))
        xlo[t_hard, -1] = np.maximum(xlo[t_hard, -1], pp.soc_term_kwh[t_hard])
        return np.minimum(xlo, xhi), xhi
    xlo = np.where(pp.soc_soft[:, None], -INF, 0.0) * np.ones((g, n))
    xhi = np.repeat(pp.soc_max_kwh[:, None], n, axis=1)
    if pp.n:
        xlo[t_hard, -1] = np.maximum(xlo[t_hard, -1], pp.soc_term_kwh[t_hard])
    return xlo, xhi


def _ewh_columns(pp: Prepared, lay: Layout, graph: StateGraph | None, rounded: bool, cols: _Columns) -> None:
    """B (spot cost, or the arc costs of the state graphs), S_on / S_off and the SoC ``x``."""
    gn = pp.g * pp.n
    bs = slice(lay.b, lay.b + gn)
    if graph is None:
        cols.cost[bs] = (pp.p_ewh_kw[:, None] * pp.price_eur_per_kwh[None, :] * pp.dt_h).ravel()
        xlo, xhi = _soc_bounds(pp, rounded)
        cols.lower[lay.x : lay.x + gn] = xlo.ravel()
        cols.upper[lay.x : lay.x + gn] = xhi.ravel()
    else:
        cols.cost[lay.arc : lay.rslack] = graph.arc_cost_eur
        cols.upper[lay.arc : lay.rslack] = 1.0
    cols.upper[bs] = 1.0
    cols.integer[bs] = True
    cols.cost[lay.son : lay.x] = pp.c_sw_eur
    cols.upper[lay.son : lay.x] = 1.0


def _pv_and_slack_columns(pp: Prepared, lay: Layout, cols: _Columns, scr: Screen | None = None) -> None:
    """Shedding (ramp columns, or the on_off binaries ``z``) and the slacks of eq. (1), (4) and (5); with a
    screen the shedding it rules out is fixed at 0."""
    nb, dt = lay.steps_min.size, pp.dt_h
    pv_use = pp.pv_kw if scr is None else np.where(scr.shed, pp.pv_kw, 0.0)
    ramp_pv = pv_use[lay.ramp_idx][:, lay.steps_min]
    if lay.n_ramp_cols < lay.ramp_idx.size:
        ramp_pv = ramp_pv.sum(axis=0, keepdims=True)
    for j in range(lay.n_ramp_cols):
        sl = slice(lay.shed + j * nb, lay.shed + (j + 1) * nb)
        cols.cost[sl] = pp.c_shed_eur_per_kwh * dt
        cols.upper[sl] = ramp_pv[j]
    for j, s in enumerate(lay.onoff_idx):
        sl = slice(lay.z + j * nb, lay.z + (j + 1) * nb)
        cols.cost[sl] = pp.c_shed_eur_per_kwh * dt * pp.pv_kw[s, lay.steps_min]
        cols.upper[sl] = 1.0 if scr is None else scr.shed[s, lay.steps_min].astype(float)
        cols.integer[sl] = True
    cols.cost[lay.over : lay.short] = PENALTY_GRID_EUR_PER_KWH * dt
    cols.cost[lay.short : lay.tshort] = PENALTY_SOC_EUR_PER_KWH
    cols.cost[lay.tshort : lay.arc] = PENALTY_TERMINAL_EUR_PER_KWH
    for r in range(pp.rows.n_rows):
        for c0 in (lay.row_over[r], lay.row_under[r]):
            if c0 >= 0:
                cols.cost[c0 : c0 + pp.n] = pp.rows.penalty_eur_per_unit_h[r] * dt


@dataclass
class _Rows:
    """The constraint rows, block by block: matrix entries (COO) and row bounds."""

    rows: list[np.ndarray] = field(default_factory=list)
    cols: list[np.ndarray] = field(default_factory=list)
    vals: list[np.ndarray] = field(default_factory=list)
    lower: list[np.ndarray] = field(default_factory=list)
    upper: list[np.ndarray] = field(default_factory=list)
    n: int = 0

    def next(self, m: int) -> np.ndarray:
        """Indices of the next ``m`` rows."""
        return self.n + np.arange(m)

    def add(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> None:
        """Entries ``a[rows[i], cols[i]] = vals[i]``."""
        self.rows.append(rows)
        self.cols.append(cols)
        self.vals.append(vals)

    def close(self, lower: np.ndarray, upper: np.ndarray) -> None:
        """Bounds of the next ``lower.size`` rows, which the entries added so far fill."""
        self.lower.append(lower)
        self.upper.append(upper)
        self.n += lower.size

    def matrix(self, n_cols: int) -> sp.csc_matrix:
        """The (n_rows, n_cols) CSC matrix, duplicate entries summed."""
        a = sp.csc_matrix(
            (np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
            shape=(self.n, n_cols),
        )
        a.sum_duplicates()
        return a


def _switching_rows(pp: Prepared, lay: Layout, rows: _Rows) -> None:
    """Eq. (7): ``B[k] - B[k-1] - S_on[k] + S_off[k] = 0`` (k = 0: ``= on_before``)."""
    gn, n = pp.g * pp.n, pp.n
    gi, ki = np.divmod(np.arange(gn), n)
    bcol, rr, prev = lay.b + np.arange(gn), rows.next(gn), ki > 0
    rows.add(rr, bcol, np.ones(gn))
    rows.add(rr[prev], bcol[prev] - 1, -np.ones(prev.sum()))
    rows.add(rr, lay.son + np.arange(gn), -np.ones(gn))
    rows.add(rr, lay.soff + np.arange(gn), np.ones(gn))
    rhs = np.where(ki == 0, pp.on_before[gi].astype(float), 0.0)
    rows.close(rhs, rhs)


def _graph_rows(pp: Prepared, lay: Layout, graph: StateGraph, rows: _Rows) -> None:
    """State graphs: unit flow per group (in - out = 0; the start node sends 1), B = sum of "on" arcs."""
    gn, n = pp.g * pp.n, pp.n
    inner = graph.node_step < n
    row_of = np.full(graph.n_nodes, -1, dtype=np.int64)
    row_of[inner] = rows.next(int(inner.sum()))
    arcs = lay.arc + np.arange(graph.arc_src.size)
    into = graph.node_step[graph.arc_dst] < n
    rows.add(row_of[graph.arc_src], arcs, -np.ones(arcs.size))
    rows.add(row_of[graph.arc_dst[into]], arcs[into], np.ones(int(into.sum())))
    rhs = np.where(graph.node_step[inner] == 0, -1.0, 0.0)
    rows.close(rhs, rhs)
    on_arcs = np.flatnonzero(graph.arc_on)
    rows.add(rows.next(gn), lay.b + np.arange(gn), np.ones(gn))
    rows.add(
        rows.n + graph.arc_group[on_arcs] * n + graph.arc_step[on_arcs], arcs[on_arcs], -np.ones(on_arcs.size)
    )
    rows.close(np.zeros(gn), np.zeros(gn))


def _dynamics_rows(pp: Prepared, lay: Layout, rows: _Rows) -> None:
    """Eq. (2)-(3): ``x[k] - x[k-1] - e B[k] = -draw[k]`` (k = 0: ``x[0] - e B[0] = soc0 - draw[0]``)."""
    gn, n = pp.g * pp.n, pp.n
    gi, ki = np.divmod(np.arange(gn), n)
    rr, xcol, prev = rows.next(gn), lay.x + np.arange(gn), ki > 0
    rows.add(rr, xcol, np.ones(gn))
    rows.add(rr[prev], xcol[prev] - 1, -np.ones(prev.sum()))
    rows.add(rr, lay.b + np.arange(gn), -pp.e_step_kwh[gi])
    rhs = -pp.draw_kwh.ravel() + np.where(ki == 0, pp.soc0_kwh[gi], 0.0)
    rows.close(rhs, rhs)


def _soft_soc_rows(pp: Prepared, lay: Layout, rows: _Rows) -> None:
    """Soft eq. (4): ``x[k] + short[k] >= 0``; soft eq. (5): ``x[N-1] + tshort >= terminal``."""
    n = pp.n
    for j, gg in enumerate(lay.soft_idx):
        rr = rows.next(n)
        rows.add(rr, lay.x + gg * n + np.arange(n), np.ones(n))
        rows.add(rr, lay.short + j * n + np.arange(n), np.ones(n))
        rows.close(np.zeros(n), np.full(n, INF))
    for j, gg in enumerate(lay.tsoft_idx):
        rows.add(np.array([rows.n, rows.n]), np.array([lay.x + gg * n + n - 1, lay.tshort + j]), np.ones(2))
        rows.close(np.array([pp.soc_term_kwh[gg]]), np.array([INF]))


def _shed_entries(
    lay: Layout, rows: _Rows, rr: np.ndarray, jj: np.ndarray, z_coef: Callable[[int], np.ndarray]
) -> None:
    """Shedding on rows ``rr``: the ramp columns of ``steps_min`` positions ``jj`` with 1, the on_off
    columns with ``z_coef(group)`` [kW]."""
    nb = lay.steps_min.size
    for j in range(lay.n_ramp_cols):
        rows.add(rr, lay.shed + j * nb + jj, np.ones(jj.size))
    for j, s in enumerate(lay.onoff_idx):
        rows.add(rr, lay.z + j * nb + jj, np.asarray(z_coef(s), dtype=float))


def _transformer_rows(pp: Prepared, lay: Layout, rows: _Rows, scr: Screen | None = None) -> None:
    """Eq. (1): ``p_min - base <= sum P B + shed + under - over <= p_max - base`` at the covered steps
    (with a screen only the sides that can bind, :mod:`controller.row_screen`)."""
    g, n = pp.g, pp.n
    emax = lay.rows_max if scr is None else lay.rows_max & scr.tr_max
    emin = lay.rows_min if scr is None else lay.rows_min & scr.tr_min
    steps_tr = np.flatnonzero(emax | emin)
    if not steps_tr.size:
        return
    base = pp.p_load_kw - pp.p_pv_kw
    m = steps_tr.size
    rr = rows.next(m)
    pos = np.full(n, -1, dtype=np.int64)
    pos[steps_tr] = np.arange(m)
    for ig in range(g):
        rows.add(rr, lay.b + ig * n + steps_tr, np.full(m, pp.p_ewh_kw[ig]))
    jj = np.flatnonzero(pos[lay.steps_min] >= 0)  # shed columns of the steps with a row
    km = lay.steps_min[jj]
    _shed_entries(lay, rows, rr[pos[km]], jj, lambda s: pp.pv_kw[s, km])
    ju = np.flatnonzero(emin[lay.steps_min])
    rows.add(rr[pos[lay.steps_min[ju]]], lay.under + ju, np.ones(ju.size))
    jo = np.flatnonzero(emax[lay.steps_max])
    rows.add(rr[pos[lay.steps_max[jo]]], lay.over + jo, -np.ones(jo.size))
    lo = np.where(emin[steps_tr], pp.p_min_kw - base[steps_tr], -INF)
    hi = np.where(emax[steps_tr], pp.p_max_kw - base[steps_tr], INF)
    rows.close(lo, hi)


def _grid_rows(
    pp: Prepared, lay: Layout, rows: _Rows, scr: Screen | None = None, scale_rows: bool = False
) -> None:
    """Grid rows, one per row and step: ``lower - c - b pv <= sum a P B - b shed + under - over
    <= upper - c - b pv`` (``shed = P_PV z`` for on_off groups; slacks only on soft rows; with a screen only
    the sides that can bind, :mod:`controller.row_screen`)."""
    rw, n = pp.rows, pp.n
    scale = row_scale(rw) if scale_rows else np.ones(rw.n_rows)
    for r in range(rw.n_rows):
        steps = np.arange(n) if scr is None else np.flatnonzero(scr.grid[r])
        m = steps.size
        if not m:
            continue
        f = scale[r]
        rr = rows.next(m)
        for ig in np.flatnonzero(rw.coef_ewh_per_kw[r]):
            rows.add(rr, lay.b + ig * n + steps, np.full(m, f * rw.coef_ewh_per_kw[r, ig] * pp.p_ewh_kw[ig]))
        for j, s in enumerate(lay.ramp_idx):
            if rw.coef_pv_per_kw[r, s] != 0.0:
                rows.add(rr, lay.shed + j * n + steps, np.full(m, -f * rw.coef_pv_per_kw[r, s]))
        for j, s in enumerate(lay.onoff_idx):
            if rw.coef_pv_per_kw[r, s] != 0.0:
                rows.add(rr, lay.z + j * n + steps, -f * rw.coef_pv_per_kw[r, s] * pp.pv_kw[s, steps])
        up = np.ones(m, dtype=bool) if scr is None else scr.upper[r, steps]
        dn = np.ones(m, dtype=bool) if scr is None else scr.lower[r, steps]
        if lay.row_over[r] >= 0:
            rows.add(rr[up], lay.row_over[r] + steps[up], np.full(int(up.sum()), -f))
        if lay.row_under[r] >= 0:
            rows.add(rr[dn], lay.row_under[r] + steps[dn], np.full(int(dn.sum()), f))
        base = rw.constant[r] + rw.coef_pv_per_kw[r] @ pp.pv_kw if pp.s else rw.constant[r].copy()
        base = base[steps]
        rows.close(np.where(dn, f * (rw.lower[r] - base), -INF), np.where(up, f * (rw.upper[r] - base), INF))


def row_scale(rw: RowArrays) -> np.ndarray:
    """Factor each grid row is multiplied by in a model built with ``scale_rows``, (R,) [kW per row unit].

    A row is written in kW-equivalents: divided by its largest coefficient per kW, so a voltage-rise row
    (coefficients near 1e-4 p.u./kW) gets entries of the order of the transformer rows instead of 1e-4
    (HiGHS's tolerances are absolute; with p.u. entries its cuts, heuristics and branching work on rows
    scaled 1e4 below the rest, and it proves far fewer of these problems within its work limit). A row in
    kW with unit coefficients (a feeder head) keeps the factor 1; a row without coefficients too. The
    slack columns of soft rows are scaled with their row, so they stay in the row's own unit.
    """
    if not rw.n_rows:
        return np.ones(0)
    biggest = np.maximum(
        np.abs(rw.coef_ewh_per_kw).max(axis=1, initial=0.0),
        np.abs(rw.coef_pv_per_kw).max(axis=1, initial=0.0),
    )
    return np.where(biggest > 0.0, 1.0 / np.where(biggest > 0.0, biggest, 1.0), 1.0)


def _cut_block(
    pp: Prepared,
    lay: Layout,
    rows: _Rows,
    step: np.ndarray,
    b_coef: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    upper_limit: bool,
    shed_coef: Callable[[int], np.ndarray] | None,
) -> None:
    """Rows ``lo <= b_coef[g] B[g, step] + under (- over if upper_limit) + shed parts <= hi``, one per cut.

    ``b_coef`` is (G, C) [kW]; ``shed_coef`` is None (no shed columns) or a function of the on_off group
    giving its (C,) coefficients [kW] (ramp shed columns then enter with 1).
    """
    c = step.size
    if c == 0:
        return
    covered = lay.steps_max if upper_limit else lay.steps_min
    pos = np.full(pp.n, -1, dtype=np.int64)
    pos[covered] = np.arange(covered.size)
    jj = pos[step]
    if np.any(jj < 0):
        raise ValueError("a rounding cut lies on a step whose eq. (1) row is not in the model")
    rr = rows.next(c)
    for gg in range(pp.g):
        rows.add(rr, lay.b + gg * pp.n + step, np.asarray(b_coef[gg], dtype=float))
    slack = lay.over if upper_limit else lay.under
    rows.add(rr, slack + jj, np.full(c, -1.0 if upper_limit else 1.0))
    if shed_coef is not None:
        _shed_entries(lay, rows, rr, jj, shed_coef)
    rows.close(np.asarray(bounds[0], dtype=float), np.asarray(bounds[1], dtype=float))


def _cut_rows(pp: Prepared, lay: Layout, cuts: RoundingCuts, rows: _Rows) -> None:
    """The rounding cuts of :mod:`controller.rounding_cuts` on eq. (1) (valid for every integer plan)."""
    g = pp.g
    cm, cx, cs, ch = cuts.step_min, cuts.step_max, cuts.step_shed, cuts.step_hull
    # heater-count cuts: coef K + shed (ramp, on/off) + under >= rhs;  coef K - over <= rhs
    coef_min = np.tile(cuts.coef_min_kw, (g, 1))
    _cut_block(
        pp,
        lay,
        rows,
        cm,
        coef_min,
        (cuts.rhs_min_kw, np.full(cm.size, INF)),
        False,
        lambda s: pp.pv_kw[s, cm],
    )
    coef_max = np.tile(cuts.coef_max_kw, (g, 1))
    _cut_block(pp, lay, rows, cx, coef_max, (np.full(cx.size, -INF), cuts.rhs_max_kw), True, None)
    # whole-group shedding cuts: sum_g P_g B + ramp shed + under + coef * (groups off) >= rhs
    coef_shed = np.repeat(pp.p_ewh_kw[:, None], cs.size, axis=1)
    _cut_block(
        pp,
        lay,
        rows,
        cs,
        coef_shed,
        (cuts.rhs_shed_kw, np.full(cs.size, INF)),
        False,
        lambda _s: cuts.coef_shed_kw,
    )
    # two-integer cuts: coef_on K + coef_off (groups of the class off) + other shed + under >= rhs
    in_class = hull_class(pp.pv_kw[:, ch], pp.pv_on_off, cuts.pv_hull_kw)

    def hull_coef(s: int) -> np.ndarray:
        """Per cut: ``coef_off`` for a group of the cut's class, its forecast [kW] for any other."""
        return np.where(in_class[s], cuts.coef_hull_off_kw, pp.pv_kw[s, ch])

    coef_hull = np.tile(cuts.coef_hull_on_kw, (g, 1))
    _cut_block(pp, lay, rows, ch, coef_hull, (cuts.rhs_hull_kw, np.full(ch.size, INF)), False, hull_coef)


def _row_cut_rows(pp: Prepared, lay: Layout, rc: RowCuts, rows: _Rows) -> None:
    """The MIR cuts on grid-row sides of :func:`controller.rounding_cuts.row_rounding_cuts` (``>= rhs``)."""
    n, c = pp.n, rc.size
    if c == 0:
        return
    rr = rows.next(c)
    mem = rc.members[rc.row]  # (C, G)
    ci, gi = np.nonzero(mem)
    rows.add(rr[ci], lay.b + gi * n + rc.step[ci], rc.coef_kw[ci])
    e = np.where(rc.upper_side[:, None], 1.0, -1.0) * pp.rows.coef_pv_per_kw[rc.row]  # (C, S)
    e = np.maximum(e, 0.0)
    for j, s in enumerate(lay.ramp_idx):
        on = np.flatnonzero(e[:, s] > 0.0)
        rows.add(rr[on], lay.shed + j * n + rc.step[on], e[on, s])
    for j, s in enumerate(lay.onoff_idx):
        on = np.flatnonzero(e[:, s] > 0.0)
        rows.add(rr[on], lay.z + j * n + rc.step[on], e[on, s] * pp.pv_kw[s, rc.step[on]])
    slack0 = np.where(rc.upper_side, lay.row_over[rc.row], lay.row_under[rc.row])
    has = np.flatnonzero(slack0 >= 0)
    rows.add(rr[has], slack0[has] + rc.step[has], np.ones(has.size))
    rows.close(rc.rhs.copy(), np.full(c, INF))


def build(
    pp: Prepared,
    rounded: bool = False,
    rows_max: np.ndarray | None = None,
    rows_min: np.ndarray | None = None,
    aggregate_ramp: bool = False,
    flow: bool = False,
    graph: StateGraph | None = None,
    cuts: RoundingCuts | None = None,
    screen: Screen | None = None,
    row_cuts: RowCuts | None = None,
    scale_rows: bool = False,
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
    flow : the state-graph form of :mod:`controller.flow` (on ``graph``, built when not given) instead of
        the switching and SoC columns.
    cuts : rounding cuts on eq. (1) (:mod:`controller.rounding_cuts`) to add as rows; their steps must be
        among ``rows_min`` / ``rows_max``. Valid for every integer plan, so the optimum is unchanged.
    screen : the exact screen of :mod:`controller.row_screen`: only the eq. (1) and grid row sides that can
        bind are written, the shedding it rules out is fixed at 0 (the optimum is unchanged).
    row_cuts : MIR cuts on grid-row sides (:func:`controller.rounding_cuts.row_rounding_cuts`), valid for
        every integer plan (needs the per-group shedding of grid rows, ``aggregate_ramp=False``).
    scale_rows : write each grid row in kW-equivalents (:func:`row_scale`) instead of its own unit; the
        feasible set and the optimum are the same.
    """
    graph = (build_graph(pp) if graph is None else graph) if flow else None
    lay = layout(pp, rows_max, rows_min, aggregate_ramp, graph)
    cols = _Columns.empty(lay.n_cols)
    _ewh_columns(pp, lay, graph, rounded, cols)
    _pv_and_slack_columns(pp, lay, cols, screen)
    rows = _Rows()
    if lay.soff > lay.son:
        _switching_rows(pp, lay, rows)
    if graph is not None:
        _graph_rows(pp, lay, graph, rows)
    else:
        _dynamics_rows(pp, lay, rows)
    _soft_soc_rows(pp, lay, rows)
    _transformer_rows(pp, lay, rows, screen)
    if cuts is not None and cuts.size:
        _cut_rows(pp, lay, cuts, rows)
    _grid_rows(pp, lay, rows, screen, scale_rows)
    if row_cuts is not None and row_cuts.size:
        _row_cut_rows(pp, lay, row_cuts, rows)
    a = rows.matrix(lay.n_cols)
    row_lower = np.concatenate(rows.lower) if rows.lower else np.zeros(0)
    row_upper = np.concatenate(rows.upper) if rows.upper else np.zeros(0)
    lp = LinearProgram(cols.cost, cols.lower, cols.upper, a, row_lower, row_upper, cols.integer)
    return MilpModel(lp=lp, layout=lay, pp=pp, flow=flow)


def start_vector(model: MilpModel, on: np.ndarray) -> np.ndarray:
    """Complete (n_cols,) primal vector of the compact model for the plan ``on`` (G, N), a MIP start.

    Every column is set consistently (switch actions, SoC, shedding, slacks), so the start is feasible and
    complete (as :meth:`controller.highs_adapter.Solver.set_start` requires); on_off PV groups are switched
    off greedily (largest first) where the plan needs shedding.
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
    shed_tot = _start_shedding(model, base, x)
    p_tr = base + shed_tot
    if lay.steps_max.size:
        x[lay.over : lay.over + lay.steps_max.size] = np.maximum(p_tr[lay.steps_max] - pp.p_max_kw, 0.0)
    if pp.rows.n_rows:
        over, under = row_excess(
            pp.rows, row_values(pp.rows, pp.p_ewh_kw, on, pp.pv_kw, plan_of(model, x)[1])
        )
        for r in range(pp.rows.n_rows):
            for c0, amount in ((lay.row_over[r], over[r]), (lay.row_under[r], under[r])):
                if c0 >= 0:
                    x[c0 : c0 + n] = amount
    return x


def _start_shedding(model: MilpModel, base_kw: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Fill the shed, ``z`` and ``under`` columns of ``x`` for the (N,) transformer power ``base_kw``
    without shedding [kW]: ramp groups first, then on_off groups largest first; returns the (N,) shed [kW]."""
    pp, lay = model.pp, model.layout
    km = lay.steps_min
    nb = km.size
    shed_tot = np.zeros(pp.n)
    if not nb:
        return shed_tot
    need = np.maximum(pp.p_min_kw - base_kw[km], 0.0)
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
    shed_tot[km] = np.maximum(pp.p_min_kw - base_kw[km], 0.0) - need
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
    return shed_tot


def plan_of(model: MilpModel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plan in a (n_cols,) solution: on/off (G, N) rounded to 0 / 1 and the shedding (S, N) [kW]
    (aggregated ramp shedding split pro rata to the forecasts)."""
    pp, lay = model.pp, model.layout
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
    return np.rint(on), shed


__all__ = ["Layout", "MilpModel", "build", "layout", "plan_of", "start_vector"]
