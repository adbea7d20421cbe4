"""Exact dynamic program for EWH groups that do not interact (transformer limits cannot bind).

Without a binding eq. (1) the objective separates per EWH group. Each on-step adds the fixed energy
``e_step = P * dt``, so the SoC at boundary ``k`` is fixed by the number of on-steps so far,
``SoC[k] = soc0 + e_step * C[k] - cum_draw[k]``; the state ``(C[k], B[k-1])`` (count x last on/off state)
carries everything eq. (2)-(7) need. The DP over at most ``(N+1) x 2`` states per step is exact:
it enumerates every plan implicitly, with the hard SoC limits as the count bounds ``lo <= C <= hi`` of
:func:`controller.formulation.count_bounds` and the soft ones as state costs.

All groups are solved at once, vectorised over (group, count, last state).
"""

from __future__ import annotations

import numpy as np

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
    inf = np.inf
    lo = pp.lo[idx]
    hi = pp.hi[idx]
    # states are stored relative to the lower count bound: j = C[k] - lo[k], 0 <= j < w
    w = int(max(np.max(hi - lo), 0)) + 1
    jj = np.arange(w)[None, :]
    e = pp.e_step_kwh[idx][:, None]
    soc0 = pp.soc0_kwh[idx][:, None]
    soft = pp.soc_soft[idx]
    csw = pp.c_sw_eur
    on_cost = pp.p_ewh_kw[idx][:, None] * pp.price_eur_per_kwh[None, :] * pp.dt_h  # (g, n)
    # step costs of ending step k off / on in state j, (n, g, w); inf outside the count bounds
    if extra_cost_eur is None:
        add0 = np.zeros((n, g, 1))
        add1 = on_cost.T[:, :, None]
    else:
        extra = np.asarray(extra_cost_eur, dtype=float).reshape(g, n, 2)
        add0 = extra[:, :, 0].T[:, :, None]
        add1 = (on_cost + extra[:, :, 1]).T[:, :, None]
    if soft.any():
        soc = (
            soc0[None]
            + e[None] * (lo[:, 1:].T[:, :, None] + jj[None])
            - pp.cum_draw_kwh[idx, 1:].T[:, :, None]
        )
        pen = np.where(soft[None, :, None], PENALTY_SOC_EUR_PER_KWH * np.maximum(-soc, 0.0), 0.0)
        add0 = add0 + pen
        add1 = add1 + pen
    outside = jj[None, :, :] > (hi[:, 1:] - lo[:, 1:]).T[:, :, None]
    add0 = np.where(outside, inf, add0)
    add1 = np.where(outside, inf, add1)
    shift = (lo[:, 1:] - lo[:, :-1]).astype(bool)  # (g, n): the lower count bound rises by 1 at step k
    # value buffers padded with inf: v_b[:, j] is stored at pad_b[:, j + 1] (b = last on/off state)
    pad0 = np.full((g, w + 3), inf)
    pad1 = np.full((g, w + 3), inf)
    ob = pp.on_before[idx].astype(bool)
    pad0[~ob, 1] = 0.0
    pad1[ob, 1] = 0.0
    came_on = np.zeros((n, g, w), dtype=bool)  # off at the optimum of (k, j, off): came from "on"
    stayed_on = np.zeros((n, g, w), dtype=bool)  # on at the optimum of (k, j, on): came from "on"
    inner = slice(1, w + 1)
    for k in range(n):
        s = shift[:, k][:, None]
        # off: C[k] = C[k+1] (source j + s); on: C[k] = C[k+1] - 1 (source j + s - 1)
        off0 = np.where(s, pad0[:, 2 : w + 2], pad0[:, inner])
        off1 = np.where(s, pad1[:, 2 : w + 2], pad1[:, inner]) + csw
        on0 = np.where(s, pad0[:, inner], pad0[:, 0:w]) + csw
        on1 = np.where(s, pad1[:, inner], pad1[:, 0:w])
        c0 = off1 < off0
        c1 = on1 <= on0
        came_on[k] = c0
        stayed_on[k] = c1
        np.add(np.where(c0, off1, off0), add0[k], out=pad0[:, inner])
        np.add(np.where(c1, on1, on0), add1[k], out=pad1[:, inner])
    v = np.stack([pad0[:, inner], pad1[:, inner]], axis=2)
    t_soft = pp.term_soft[idx]
    if t_soft.any():
        soc_n = soc0 + e * (lo[:, n][:, None] + jj) - pp.cum_draw_kwh[idx, n][:, None]
        tpen = PENALTY_TERMINAL_EUR_PER_KWH * np.maximum(pp.soc_term_kwh[idx][:, None] - soc_n, 0.0)
        v = v + np.where(t_soft[:, None], tpen, 0.0)[:, :, None]
    flat = v.reshape(g, -1)
    best = np.argmin(flat, axis=1)
    cost = flat[np.arange(g), best]
    j = best // 2
    b = best % 2
    on = np.zeros((g, n), dtype=bool)
    r = np.arange(g)
    shift_i = shift.astype(np.int64)
    for k in range(n - 1, -1, -1):
        on[:, k] = b == 1
        prev_on = np.where(b == 1, stayed_on[k, r, j], came_on[k, r, j])
        j = j + shift_i[:, k] - b
        b = prev_on.astype(np.int64)
    return on, cost
