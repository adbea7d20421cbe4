"""Exact screening of the grid rows, eq. (1) and the shedding columns of a problem with grid rows.

Every row side is a linear function of the decisions at one step (:mod:`controller.grid_rows`)::

    value[r, k] = constant[r, k] + sum_g a[r, g] B[g, k] + sum_s b[r, s] d[s, k]

with ``a = coef_ewh * P_ewh``, the delivered PV ``d = P_pv - P_shed`` and, for eq. (1),
``p_tr[k] = load[k] + sum_g P_g B[g, k] - sum_s d[s, k]`` (``a = P``, ``b = -1``). Every feasible plan lies in
the box ``bmin[g, k] <= B[g, k] <= bmax[g, k]`` (``bmin = max(0, lo[k+1] - hi[k])``,
``bmax = min(1, hi[k+1] - lo[k])`` from the count bounds ``lo``, ``hi`` of
:func:`controller.formulation.count_bounds`, which every plan meets) and ``dmin[s, k] <= d[s, k] <= P_pv``.
The range of a side over the box is a sum of per-term extremes, so:

1. **Row sides.** If the largest value over the box is ``<= upper`` (the smallest ``>= lower``), that side
   holds for every plan; it and its slack (zero at every optimum) are dropped at that step. Sides are kept
   whenever the range reaches the limit within a tolerance (keeping a redundant row is always exact).
2. **Shedding.** Shedding group ``s`` at step ``k`` only moves sides: it lowers the value of the rows with
   ``b[r, s] > 0`` (helps their ``upper``, hurts their ``lower``), raises it for ``b[r, s] < 0`` and raises
   ``p_tr`` (helps ``p_min``, hurts ``p_max``). If no side it helps can bind at ``k``, then in any solution
   setting ``P_shed[s, k] = 0`` keeps every side it helped satisfied (they hold for every plan), moves the
   others towards their limits' inside (their slacks do not grow) and saves ``c_shed * P_shed * dt``: some
   optimum sheds nothing there, and the column is fixed at 0 (``dmin = P_pv``).
3. The box shrinks with every fixed column, so steps 1-2 repeat on it until nothing changes (each round is
   the same argument on the restricted problem, whose optimum equals the full problem's).

Eq. (1) is screened the same way: ``p_max`` can bind only where all heaters that can be on, plus every
sheddable kW, exceed it; ``p_min`` only where the heaters that must be on and all PV delivered fall below it
(:func:`controller.formulation.binding_steps` is the special case without rows and without count bounds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.formulation import Prepared

#: Relative tolerance of "can bind" [-]: a side is kept when its range comes this close to its limit.
BIND_RTOL = 1e-9
#: Screening rounds at most (each one fixes more shedding or drops more sides, or stops).
MAX_ROUNDS = 5


@dataclass(frozen=True)
class Screen:
    """Which sides and columns the exact models need (``True``: keep).

    Attributes
    ----------
    upper, lower : (R, N) bool, grid row side can bind at the step.
    shed : (S, N) bool, shedding the PV group at the step can pay off (elsewhere fixed at 0).
    tr_max, tr_min : (N,) bool, eq. (1)'s ``p_max`` / ``p_min`` can bind at the step.
    """

    upper: np.ndarray
    lower: np.ndarray
    shed: np.ndarray
    tr_max: np.ndarray
    tr_min: np.ndarray

    @property
    def grid(self) -> np.ndarray:
        """(R, N) bool, the row has a side at the step."""
        return self.upper | self.lower


def heater_box(pp: Prepared) -> tuple[np.ndarray, np.ndarray]:
    """(G, N) bounds ``bmin``, ``bmax`` of ``B[g, k]`` implied by the count bounds (0 / 1 each)."""
    bmin = np.clip(pp.lo[:, 1:] - pp.hi[:, :-1], 0, 1).astype(float)
    bmax = np.clip(pp.hi[:, 1:] - pp.lo[:, :-1], 0, 1).astype(float)
    return bmin, np.maximum(bmax, bmin)


def _tol(limit: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return BIND_RTOL * np.maximum(np.maximum(np.abs(limit), scale), 1e-12)


def screen(pp: Prepared) -> Screen:
    """The exact screen of ``pp`` (module docstring); without grid rows only eq. (1) and shedding."""
    rw, n = pp.rows, pp.n
    bmin, bmax = heater_box(pp)
    a = rw.coef_ewh_per_kw * pp.p_ewh_kw[None, :]  # (R, G)
    b = rw.coef_pv_per_kw  # (R, S)
    pos, neg = np.maximum(a, 0.0), np.minimum(a, 0.0)
    ewh_hi = pos @ bmax + neg @ bmin  # (R, N)
    ewh_lo = pos @ bmin + neg @ bmax
    bp, bn = np.maximum(b, 0.0), np.minimum(b, 0.0)
    scale_r = np.abs(rw.constant) + np.abs(a) @ np.ones((pp.g, n)) + np.abs(b) @ pp.pv_kw
    tol_up = _tol(np.where(np.isfinite(rw.upper), rw.upper, 0.0)[:, None], scale_r)
    tol_lo = _tol(np.where(np.isfinite(rw.lower), rw.lower, 0.0)[:, None], scale_r)
    p = pp.p_ewh_kw
    tr_hi_ewh, tr_lo_ewh = p @ bmax, p @ bmin
    scale_t = np.abs(pp.p_load_kw) + p.sum() + pp.p_pv_kw
    tol_tmax = _tol(np.full(n, pp.p_max_kw), scale_t)
    tol_tmin = _tol(np.full(n, pp.p_min_kw), scale_t)
    shed = pp.pv_kw > 0.0
    for _ in range(MAX_ROUNDS):
        dmin = np.where(shed, 0.0, pp.pv_kw)  # (S, N); dmax = pv
        hi = rw.constant + ewh_hi + bp @ pp.pv_kw + bn @ dmin
        lo = rw.constant + ewh_lo + bp @ dmin + bn @ pp.pv_kw
        upper = hi > rw.upper[:, None] - tol_up
        lower = lo < rw.lower[:, None] + tol_lo
        # eq. (1) is planned against the delivered PV plus the spike (``p_pv_spike_kw``; 0 without a peak)
        tr_max = pp.p_load_kw + tr_hi_ewh - dmin.sum(axis=0) - pp.p_pv_spike_kw > pp.p_max_kw - tol_tmax
        tr_min = pp.p_load_kw + tr_lo_ewh - pp.p_pv_kw < pp.p_min_kw + tol_tmin
        helps = (
            ((b > 0.0).astype(float).T @ upper.astype(float))
            + ((b < 0.0).astype(float).T @ lower.astype(float))
        ) > 0  # (S, N): a side this shedding helps can bind
        new_shed = shed & (helps | tr_min[None, :])
        if np.array_equal(new_shed, shed):
            break
        shed = new_shed
    return Screen(upper=upper, lower=lower, shed=shed, tr_max=tr_max, tr_min=tr_min)


def full_screen(pp: Prepared) -> Screen:
    """The screen that keeps everything (every side, eq. (1) and shedding at every step)."""
    r, n = pp.rows.n_rows, pp.n
    fin_u = np.isfinite(pp.rows.upper)[:, None] & np.ones((r, n), dtype=bool)
    fin_l = np.isfinite(pp.rows.lower)[:, None] & np.ones((r, n), dtype=bool)
    one = np.ones(n, dtype=bool)
    return Screen(fin_u, fin_l, np.ones((pp.s, n), dtype=bool), one, one.copy())


__all__ = ["BIND_RTOL", "Screen", "full_screen", "heater_box", "screen"]
