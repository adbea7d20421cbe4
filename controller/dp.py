"""Exact dynamic program for EWH groups that do not interact (transformer limits cannot bind).

Without a binding eq. (1) the objective separates per EWH group. Each on-step adds the fixed energy
``e_step = P * dt``, so the SoC at boundary ``k`` is fixed by the number of on-steps so far,
``SoC[k] = soc0 + e_step * C[k] - cum_draw[k]``; the state ``(C[k], B[k-1])`` (count x last on/off state)
carries everything eq. (2)-(7) need. The DP over at most ``(N+1) x 2`` states per step is exact:
it enumerates every plan implicitly, with the hard SoC limits as the count bounds ``lo <= C <= hi`` of
:func:`controller.formulation.count_bounds` and the soft ones as state costs.

All groups are solved at once: with numba the compiled pass visits only the counts each step's bounds
allow and computes the step costs there; without it, numpy builds the step costs of every (step, group,
count) and updates all of them per step (:mod:`controller.dp_kernels`, the same results bit for bit).
"""

from __future__ import annotations

import numpy as np

from controller.dp_kernels import (
    COMPILED,
    BandCosts,
    backtrack,
    forward_band,
    forward_numpy,
    step_costs_numpy,
)
from controller.formulation import PENALTY_SOC_EUR_PER_KWH, PENALTY_TERMINAL_EUR_PER_KWH, Prepared


def solve_groups(
    pp: Prepared,
    extra_cost_eur: np.ndarray | None = None,
    groups: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal on/off plan of each group on its own.

    Parameters
    ----------
    pp : prepared problem.
    extra_cost_eur : optional (G', N, 2) additional cost of being off / on at each step [EUR]
        (column generation prices the transformer coupling with it).
    groups : optional indices of the groups to solve (default all); ``extra_cost_eur`` is aligned with it.

    Returns
    -------
    on : (G', N) bool, optimal plans.
    cost_eur : (G',) optimal cost of each group (spot + switching + soft-SoC penalties + extra) [EUR].
    """
    idx = np.arange(pp.g) if groups is None else np.asarray(groups)
    g, n = idx.size, pp.n
    lo = pp.lo[idx]
    hi = pp.hi[idx]
    # states are indexed by the count itself, c = C[k] in 0..n
    w = n + 1
    cc = np.arange(w)[None, :]
    e = pp.e_step_kwh[idx][:, None]
    soc0 = pp.soc0_kwh[idx][:, None]
    csw = pp.c_sw_eur
    on_cost = pp.p_ewh_kw[idx][:, None] * pp.price_eur_per_kwh[None, :] * pp.dt_h  # (g, n)
    if extra_cost_eur is None:
        extra0 = extra1 = np.zeros((g, n))
    else:
        extra = np.asarray(extra_cost_eur, dtype=float).reshape(g, n, 2)
        extra0, extra1 = np.ascontiguousarray(extra[:, :, 0]), np.ascontiguousarray(extra[:, :, 1])
    costs = BandCosts(
        on_cost=on_cost,
        extra0=extra0,
        extra1=extra1,
        soc0_kwh=pp.soc0_kwh[idx],
        e_step_kwh=pp.e_step_kwh[idx],
        cum_draw_kwh=np.ascontiguousarray(pp.cum_draw_kwh[idx]),
        soft=np.ascontiguousarray(pp.soc_soft[idx]),
        pen_eur_per_kwh=PENALTY_SOC_EUR_PER_KWH,
        lo=np.ascontiguousarray(lo, dtype=np.int64),
        hi=np.ascontiguousarray(hi, dtype=np.int64),
    )
    on_before = np.ascontiguousarray(pp.on_before[idx], dtype=np.bool_)
    if COMPILED:
        # the count band only, step costs where they are needed
        v, from_on = forward_band(*costs, csw, on_before)
    else:
        v, from_on = forward_numpy(*step_costs_numpy(costs), csw, on_before)
    t_soft = pp.term_soft[idx]
    if t_soft.any():
        soc_n = soc0 + e * cc - pp.cum_draw_kwh[idx, n][:, None]
        tpen = PENALTY_TERMINAL_EUR_PER_KWH * np.maximum(pp.soc_term_kwh[idx][:, None] - soc_n, 0.0)
        v = v + np.where(t_soft[:, None], tpen, 0.0)[:, :, None]
    flat = v.reshape(g, -1)
    best = np.argmin(flat, axis=1)
    cost = flat[np.arange(g), best]
    c = best // 2
    b = best % 2
    on = backtrack(from_on, c.astype(np.int64), b.astype(np.int64))
    return on, cost
