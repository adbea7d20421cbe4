"""Shared pre- and post-processing of the eq. (1)-(7) problem, used by every solver route.

Everything a route needs besides the solver itself lives here, so that all routes solve *the same*
problem and report it the same way:

* :func:`prepare` turns a validated :class:`~controller.problem.ControlProblem` into dense arrays
  (``Prepared``) and decides, per EWH group, whether its SoC limits are hard or soft;
* :func:`count_bounds` gives, per group and step boundary, the range of the number of on-steps
  ``C[k] = B[0] + ... + B[k-1]`` that the SoC limits allow (the "rounded SoC bounds");
* :func:`binding_steps` screens which steps of eq. (1) can bind at all;
* :func:`build_result` rebuilds the schedule, the objective split and the limit violations from the
  on/off plan and the shedding, identically for every route.

Soft limits (the problem as stated may be infeasible)
-----------------------------------------------------
* Transformer limits of eq. (1): slacks ``p_over_kw`` / ``p_under_kw`` >= 0 on every step, penalised with
  :data:`PENALTY_GRID_EUR_PER_KWH` per kWh (power x step length).
* Soft grid rows (:class:`~controller.problem.GridLimitRow`): the same slacks per row and step, in the row's
  unit, penalised with the row's ``penalty_eur_per_unit_h`` x step length; hard rows have none.
* SoC lower bound of eq. (4) and terminal SoC of eq. (5): *hard* for every group that can meet them on its
  own (decided exactly from the count bounds, so a water heater is never traded against money while it can
  still be kept warm); otherwise soft, with shortfall variables penalised with
  :data:`PENALTY_SOC_EUR_PER_KWH` per kWh below zero at every step boundary and
  :data:`PENALTY_TERMINAL_EUR_PER_KWH` per kWh below the terminal minimum.
* The SoC upper bound is always hard: switching off is always possible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.dp_kernels import propagate
from controller.grid_rows import RowArrays, no_rows, row_excess, row_values, row_violations, stack_rows
from controller.problem import PENALTY_GRID_EUR_PER_KWH, ControlProblem, PvControl
from controller.pv_peak import pv_spike_kw, rows_at_peak, transformer_spike_kw
from controller.result import LimitViolation, Schedule, SolveResult, SolveStatus

#: Penalty on SoC below zero, per kWh and per step boundary [EUR/kWh] (only for groups that cannot avoid it).
PENALTY_SOC_EUR_PER_KWH = 1000.0
#: Penalty on the terminal SoC below its minimum [EUR/kWh] (only for groups that cannot avoid it).
PENALTY_TERMINAL_EUR_PER_KWH = 1000.0
#: Tolerance on SoC limits when rounding them to reachable levels [kWh].
SOC_TOL_KWH = 1e-7


@dataclass(frozen=True)
class Prepared:
    """Dense arrays of one problem (G EWH groups, S PV groups, N steps).

    Attributes
    ----------
    n, g, s : horizon [steps], number of EWH and PV groups.
    dt_h : step length [h].
    price_eur_per_kwh : (N,) spot price [EUR/kWh].
    p_load_kw : (N,) passive load [kW].
    p_pv_kw : (N,) summed PV that eq. (1) is planned against: the forecast mean plus ``p_pv_spike_kw``
        [kW] (zeros with ``ignore_grid``).
    p_ewh_kw : (G,) rated power per group [kW].
    e_step_kwh : (G,) energy of one on-step, ``p_ewh_kw * dt_h`` [kWh].
    soc0_kwh, soc_max_kwh, soc_term_kwh : (G,) initial SoC, capacity, terminal minimum [kWh].
    draw_kwh : (G, N) draw per step [kWh]; ``cum_draw_kwh`` : (G, N+1) cumulative, starting at 0 [kWh].
    on_before : (G,) bool, state before the first step.
    pv_kw : (S, N) PV forecast per group [kW]; ``pv_on_off`` : (S,) bool, group switched off whole.
    soc_soft, term_soft : (G,) bool, whether the group's SoC lower bound / terminal bound are soft.
    lo, hi : (G, N+1) int, bounds on the on-step count ``C[k]`` (see :func:`count_bounds`).
    ignore_grid : ``no_dr`` baseline.
    rows : the grid rows (R = 0 with ``ignore_grid``), their PV term at the peak where one is given
        (:func:`controller.pv_peak.rows_at_peak`).
    p_pv_spike_kw : (N,) summed PV spike (peak - mean) that eq. (1) takes into account
        (:func:`controller.pv_peak.transformer_spike_kw`) [kW]; zeros without a peak or with ``ignore_grid``.
    """

    n: int
    g: int
    s: int
    dt_h: float
    price_eur_per_kwh: np.ndarray
    p_load_kw: np.ndarray
    p_pv_kw: np.ndarray
    p_ewh_kw: np.ndarray
    e_step_kwh: np.ndarray
    soc0_kwh: np.ndarray
    soc_max_kwh: np.ndarray
    soc_term_kwh: np.ndarray
    draw_kwh: np.ndarray
    cum_draw_kwh: np.ndarray
    on_before: np.ndarray
    pv_kw: np.ndarray
    pv_on_off: np.ndarray
    soc_soft: np.ndarray
    term_soft: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    p_min_kw: float
    p_max_kw: float
    c_shed_eur_per_kwh: float
    c_sw_eur: float
    ignore_grid: bool
    rows: RowArrays
    p_pv_spike_kw: np.ndarray


def _propagate(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Close count bounds under ``0 <= C[k+1] - C[k] <= 1`` (one forward and one backward pass).

    Parameters
    ----------
    lo, hi : (G, N+1) int bounds on ``C``.
    """
    lo = np.array(lo, dtype=np.int64)
    hi = np.array(hi, dtype=np.int64)
    propagate(lo, hi)
    return lo, hi


def count_bounds(
    soc0_kwh: np.ndarray,
    soc_max_kwh: np.ndarray,
    soc_term_kwh: np.ndarray,
    e_step_kwh: np.ndarray,
    cum_draw_kwh: np.ndarray,
    soc_lower: np.ndarray,
    terminal: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Rounded SoC bounds: the range of the on-step count ``C[k]`` at every step boundary.

    ``SoC[k] = soc0 + e_step * C[k] - cum_draw[k]`` (eq. 2-3), so ``0 <= SoC[k] <= soc_max`` (eq. 4) and
    ``SoC[N] >= soc_term`` (eq. 5) with integer ``C[k]`` read
    ``ceil((cum_draw[k] - soc0) / e_step) <= C[k] <= floor((soc_max + cum_draw[k] - soc0) / e_step)``;
    with ``C[0] = 0`` and ``0 <= C[k+1] - C[k] <= 1`` the bounds are then closed by propagation.
    No integer plan is cut off, so the optimum is unchanged, but the LP relaxation becomes much tighter.

    Parameters
    ----------
    soc0_kwh, soc_max_kwh, soc_term_kwh, e_step_kwh : (G,) [kWh].
    cum_draw_kwh : (G, N+1) cumulative draw [kWh].
    soc_lower : (G,) bool, apply the lower SoC bound (hard) to the group.
    terminal : (G,) bool, apply the terminal bound (hard) to the group.

    Returns
    -------
    lo, hi : (G, N+1) int; ``lo > hi`` somewhere means the hard limits cannot be met.
    """
    _g, n1 = cum_draw_kwh.shape
    e = e_step_kwh[:, None]
    steps = np.arange(n1)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        raw_lo = np.ceil((cum_draw_kwh - soc0_kwh[:, None] - SOC_TOL_KWH) / e)
        raw_hi = np.floor((soc_max_kwh[:, None] + cum_draw_kwh - soc0_kwh[:, None] + SOC_TOL_KWH) / e)
    zero_p = e_step_kwh <= 0
    raw_lo = np.where(zero_p[:, None], 0.0, raw_lo)
    raw_hi = np.where(zero_p[:, None], float(n1), raw_hi)
    lo = np.where(soc_lower[:, None], np.maximum(raw_lo, 0.0), 0.0)
    hi = np.minimum(raw_hi, steps)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = np.ceil((soc_term_kwh + cum_draw_kwh[:, -1] - soc0_kwh - SOC_TOL_KWH) / e_step_kwh)
    t_lo = np.where(zero_p, 0.0, t_lo)
    lo[:, -1] = np.where(terminal, np.maximum(lo[:, -1], t_lo), lo[:, -1])
    lo[:, 0] = 0.0
    hi[:, 0] = 0.0
    lo_i = np.clip(lo, -1, n1 + 1).astype(np.int64)
    hi_i = np.clip(hi, -1, n1 + 1).astype(np.int64)
    # an empty heater (p = 0) is only infeasible through its draws; let the check below see it
    return _propagate(lo_i, hi_i)


def _feasible(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.all(lo <= hi, axis=1)


def prepare(p: ControlProblem) -> Prepared:
    """Dense arrays and the hard/soft decision for a validated problem."""
    n = p.n_steps
    dt_h = p.dt_h
    g = len(p.ewh_groups)
    s = len(p.pv_groups)
    p_ewh = np.array([e.p_rated_kw for e in p.ewh_groups], dtype=float)
    soc0 = np.array([e.soc_kwh for e in p.ewh_groups], dtype=float)
    smax = np.array([e.soc_max_kwh for e in p.ewh_groups], dtype=float)
    sterm = np.array([e.soc_terminal_min_kwh for e in p.ewh_groups], dtype=float)
    draw = np.array([np.asarray(e.draw_kwh, dtype=float) for e in p.ewh_groups]).reshape(g, n)
    cum = np.concatenate([np.zeros((g, 1)), np.cumsum(draw, axis=1)], axis=1)
    on_before = np.array([bool(e.on_before) for e in p.ewh_groups], dtype=bool)
    if s:
        pv = np.array([np.asarray(v.p_forecast_kw, dtype=float) for v in p.pv_groups]).reshape(s, n)
        pv_on_off = np.array([v.control == PvControl.ON_OFF for v in p.pv_groups], dtype=bool)
    else:
        pv = np.zeros((0, n))
        pv_on_off = np.zeros(0, dtype=bool)
    e_step = p_ewh * dt_h
    ones = np.ones(g, dtype=bool)
    lo, hi = count_bounds(soc0, smax, sterm, e_step, cum, ones, ones)
    ok_all = _feasible(lo, hi)
    lo2, hi2 = count_bounds(soc0, smax, sterm, e_step, cum, ones, np.zeros(g, dtype=bool))
    ok_soc = _feasible(lo2, hi2)
    soc_soft = ~ok_soc
    term_soft = ~ok_all
    lo3, hi3 = count_bounds(soc0, smax, sterm, e_step, cum, ~soc_soft, ~term_soft)
    p_load = np.asarray(p.p_load_kw, dtype=float)
    rows = no_rows(g, s, n) if p.ignore_grid else stack_rows(p.grid_rows, g, s, n)
    p_pv = pv.sum(axis=0) if (s and not p.ignore_grid) else np.zeros(n)
    spike_tr = np.zeros(n)
    spike = None if p.ignore_grid else pv_spike_kw(p)
    if spike is not None:
        spike_tr = transformer_spike_kw(p_load, pv, spike, float(p.p_min_kw))
        p_pv = p_pv + spike_tr
        rows = rows_at_peak(rows, p_ewh, pv, spike)
    return Prepared(
        n=n,
        g=g,
        s=s,
        dt_h=dt_h,
        price_eur_per_kwh=np.asarray(p.price_eur_per_mwh, dtype=float) / 1000.0,
        p_load_kw=p_load,
        p_pv_kw=p_pv,
        p_ewh_kw=p_ewh,
        e_step_kwh=e_step,
        soc0_kwh=soc0,
        soc_max_kwh=smax,
        soc_term_kwh=sterm,
        draw_kwh=draw,
        cum_draw_kwh=cum,
        on_before=on_before,
        pv_kw=pv,
        pv_on_off=pv_on_off,
        soc_soft=soc_soft,
        term_soft=term_soft,
        lo=lo3,
        hi=hi3,
        p_min_kw=float(p.p_min_kw),
        p_max_kw=float(p.p_max_kw),
        c_shed_eur_per_kwh=float(p.c_shed_eur_per_kwh),
        c_sw_eur=float(p.c_sw_eur),
        ignore_grid=bool(p.ignore_grid),
        rows=rows,
        p_pv_spike_kw=spike_tr,
    )


def binding_steps(pp: Prepared) -> tuple[np.ndarray, np.ndarray]:
    """Steps at which the transformer limits of eq. (1) can bind at all.

    ``p_max`` can only bind where all EWH groups on (and no shedding) would exceed it; ``p_min`` only where
    all groups off and nothing shed would fall below it. Elsewhere the row is redundant (and shedding is
    never useful, since it only raises the transformer power at a cost).

    Returns
    -------
    can_max, can_min : (N,) bool.
    """
    if pp.ignore_grid:
        z = np.zeros(pp.n, dtype=bool)
        return z, z
    base = pp.p_load_kw - pp.p_pv_kw
    can_max = base + pp.p_ewh_kw.sum() > pp.p_max_kw + 1e-9
    can_min = base < pp.p_min_kw - 1e-9
    return can_max, can_min


def soc_trajectory(pp: Prepared, on: np.ndarray) -> np.ndarray:
    """SoC at every step boundary, (G, N+1) [kWh], from the on/off plan ``on`` (G, N)."""
    c = np.concatenate([np.zeros((pp.g, 1)), np.cumsum(on, axis=1)], axis=1)
    return pp.soc0_kwh[:, None] + pp.e_step_kwh[:, None] * c - pp.cum_draw_kwh


def _violation(limit: str, group: int | None, amount: np.ndarray, weight: float) -> LimitViolation | None:
    """Violation record from the per-step amounts (power [kW] or energy [kWh]); ``weight`` to integrate."""
    tol = 1e-6
    idx = np.flatnonzero(amount > tol)
    if idx.size == 0:
        return None
    return LimitViolation(
        limit=limit,
        group=group,
        max_violation=float(amount.max()),
        total=float(amount[idx].sum() * weight),
        steps=tuple(int(i) for i in idx),
    )


def evaluate(pp: Prepared, on: np.ndarray, shed_kw: np.ndarray) -> dict[str, object]:
    """Objective parts, slack amounts and the schedule of a plan (the same for every route).

    Parameters
    ----------
    on : (G, N) 0/1 plan. shed_kw : (S, N) shed PV power [kW].
    """
    on = np.asarray(np.rint(on), dtype=bool)
    shed_kw = np.clip(np.asarray(shed_kw, dtype=float).reshape(pp.s, pp.n), 0.0, pp.pv_kw)
    prev = np.concatenate([pp.on_before[:, None], on[:, :-1]], axis=1)
    s_on = on & ~prev
    s_off = ~on & prev
    soc = soc_trajectory(pp, on)
    e_ewh = pp.p_ewh_kw @ on
    # planned transformer power at the PV eq. (1) is planned against (for no_dr with the PV forecast as
    # given, although the plan ignores it)
    p_tr = pp.p_load_kw - pp.pv_kw.sum(axis=0) - pp.p_pv_spike_kw + shed_kw.sum(axis=0) + e_ewh
    spot = float(np.sum(pp.price_eur_per_kwh * e_ewh) * pp.dt_h)
    shed = float(pp.c_shed_eur_per_kwh * shed_kw.sum() * pp.dt_h)
    sw = float(pp.c_sw_eur * (s_on.sum() + s_off.sum()))
    viol: list[LimitViolation] = []
    penalty = 0.0
    if not pp.ignore_grid:
        over = np.maximum(p_tr - pp.p_max_kw, 0.0)
        under = np.maximum(pp.p_min_kw - p_tr, 0.0)
        penalty += PENALTY_GRID_EUR_PER_KWH * pp.dt_h * float(over.sum() + under.sum())
        for name, a in (("p_max_kw", over), ("p_min_kw", under)):
            v = _violation(name, None, a, pp.dt_h)
            if v is not None:
                viol.append(v)
    for i in range(pp.g):
        short = np.maximum(-soc[i, 1:], 0.0)
        penalty += PENALTY_SOC_EUR_PER_KWH * float(short.sum())
        v = _violation("soc_min_kwh", i, short, 1.0)
        if v is not None:
            viol.append(v)
        t_short = max(pp.soc_term_kwh[i] - soc[i, -1], 0.0)
        penalty += PENALTY_TERMINAL_EUR_PER_KWH * t_short
        v = _violation("soc_terminal_min_kwh", i, np.array([t_short]), 1.0)
        if v is not None:
            viol.append(
                LimitViolation(v.limit, i, v.max_violation, v.total, (pp.n - 1,)),
            )
    rows = pp.rows
    values = row_values(rows, pp.p_ewh_kw, on, pp.pv_kw, shed_kw)
    r_over, r_under = row_excess(rows, values)
    r_amount = (r_over + r_under)[rows.soft].sum(axis=1)
    penalty += pp.dt_h * float(rows.penalty_eur_per_unit_h[rows.soft] @ r_amount)
    viol.extend(row_violations(rows, values, pp.dt_h))
    schedule = Schedule(
        ewh_on=on,
        switch_on=s_on,
        switch_off=s_off,
        pv_shed_kw=shed_kw,
        soc_kwh=soc,
        p_transformer_kw=p_tr,
        grid_row_values=values,
    )
    return {
        "spot": spot,
        "shed": shed,
        "sw": sw,
        "penalty": penalty,
        "schedule": schedule,
        "violations": tuple(viol),
    }


def build_result(
    pp: Prepared,
    on: np.ndarray | None,
    shed_kw: np.ndarray | None,
    status: SolveStatus,
    termination: str,
    mip_gap: float,
    seconds: float,
    route: str,
) -> SolveResult:
    """Typed result from a plan; ``on is None`` gives a result without schedule."""
    if on is None or shed_kw is None:
        return SolveResult(
            status=status,
            termination=termination,
            objective_eur=math.nan,
            spot_cost_eur=math.nan,
            shed_cost_eur=math.nan,
            switching_cost_eur=math.nan,
            slack_penalty_eur=math.nan,
            mip_gap=math.inf if not math.isfinite(mip_gap) else mip_gap,
            solve_seconds=seconds,
            route=route,
            schedule=None,
        )
    ev = evaluate(pp, on, shed_kw)
    spot, shed, sw, pen = (float(ev[k]) for k in ("spot", "shed", "sw", "penalty"))  # type: ignore[arg-type]
    return SolveResult(
        status=status,
        termination=termination,
        objective_eur=spot + shed + sw,
        spot_cost_eur=spot,
        shed_cost_eur=shed,
        switching_cost_eur=sw,
        slack_penalty_eur=pen,
        mip_gap=float(mip_gap),
        solve_seconds=seconds,
        route=route,
        schedule=ev["schedule"],  # type: ignore[arg-type]
        violations=ev["violations"],  # type: ignore[arg-type]
    )
