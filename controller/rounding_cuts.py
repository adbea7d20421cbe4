"""Mixed-integer rounding (MIR) cuts on eq. (1) when every EWH group has the same rated power.

With equal powers ``P`` the EWH part of eq. (1) at step ``k`` is ``P * K`` with the integer count
``K = sum_g B[g, k]`` of groups on. One row of eq. (1) and its non-negative continuous parts give:

- lower limit, ``P*K + shed + under >= need`` with ``need = p_min - (load - pv)``, ``q = need / P``,
  ``f = q - floor(q)``: every integer ``K`` satisfies ``shed + under + P*f*K >= P*f*ceil(q)``
  (``shed`` is all PV shed at the step, ramp or on/off, ``under`` the grid slack);
- upper limit, ``P*K + shed - over <= cap`` with ``cap = p_max - (load - pv)``, ``q = cap / P``:
  every integer ``K`` satisfies ``P*(1-f)*K - over <= P*(1-f)*floor(q)`` (``shed >= 0`` is dropped).

Both are valid for every integer plan (shown in ``docs/controller.md``), so they never cut off a solution,
but they cut off the fractional mixes of plans that make the LP bound of the coupled problem weak: on the
summer days of the MPC benchmark they close the Lagrangian gap of the column generation from 1e-4..1e-2 to
machine precision in most hours. A cut is only made where it is not redundant (``0 < f`` and the limit can
still be met with fewer than all groups on).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.formulation import Prepared

#: Smallest fractional part [-] for which a cut is made (below it the row is integral already).
MIN_FRACTION = 1e-6


@dataclass(frozen=True)
class RoundingCuts:
    """Cuts of one problem, each on one step.

    Attributes
    ----------
    step_min, step_max : (Cm,), (Cx,) int, steps of the lower / upper limit cuts.
    coef_min_kw, coef_max_kw : (Cm,), (Cx,) coefficient of each group's on-state [kW] (``P*f``, ``P*(1-f)``).
    rhs_min_kw : (Cm,) right-hand side of ``shed + under + coef*K >= rhs`` [kW].
    rhs_max_kw : (Cx,) right-hand side of ``coef*K - over <= rhs`` [kW].
    """

    step_min: np.ndarray
    coef_min_kw: np.ndarray
    rhs_min_kw: np.ndarray
    step_max: np.ndarray
    coef_max_kw: np.ndarray
    rhs_max_kw: np.ndarray

    @property
    def size(self) -> int:
        """Number of cuts."""
        return int(self.step_min.size + self.step_max.size)


def _empty() -> RoundingCuts:
    e = np.zeros(0)
    i = np.zeros(0, dtype=int)
    return RoundingCuts(i, e, e, i, e, e)


def rounding_cuts(pp: Prepared, steps_max: np.ndarray, steps_min: np.ndarray) -> RoundingCuts:
    """MIR cuts at the steps where eq. (1) can bind; none if the groups' rated powers differ.

    Parameters
    ----------
    pp : prepared problem.
    steps_max, steps_min : (N,) bool steps at which the upper / lower limit can bind.
    """
    if pp.g == 0 or not np.allclose(pp.p_ewh_kw, pp.p_ewh_kw[0], rtol=0.0, atol=1e-9):
        return _empty()
    p = float(pp.p_ewh_kw[0])
    if p <= 0:
        return _empty()
    base = pp.p_load_kw - pp.p_pv_kw
    km = np.flatnonzero(steps_min)
    q = (pp.p_min_kw - base[km]) / p
    f = q - np.floor(q)
    keep = (f > MIN_FRACTION) & (f < 1 - MIN_FRACTION) & (q < pp.g)
    km, q, f = km[keep], q[keep], f[keep]
    kx = np.flatnonzero(steps_max)
    qx = (pp.p_max_kw - base[kx]) / p
    fx = qx - np.floor(qx)
    keepx = (fx > MIN_FRACTION) & (fx < 1 - MIN_FRACTION) & (qx < pp.g)
    kx, qx, fx = kx[keepx], qx[keepx], fx[keepx]
    return RoundingCuts(
        step_min=km,
        coef_min_kw=p * f,
        rhs_min_kw=p * f * np.ceil(q),
        step_max=kx,
        coef_max_kw=p * (1 - fx),
        rhs_max_kw=p * (1 - fx) * np.floor(qx),
    )


def cuts_hold(
    cuts: RoundingCuts, pp: Prepared, on: np.ndarray, shed_kw: np.ndarray, tol: float = 1e-7
) -> bool:
    """Whether an integer plan satisfies every cut (a test helper: valid cuts hold on every feasible plan).

    ``on`` is (G, N) bool, ``shed_kw`` (S, N); the grid slacks are the smallest that make eq. (1) hold.
    """
    on = np.asarray(on, dtype=float)
    k_on = on.sum(axis=0)
    base = pp.p_load_kw - pp.p_pv_kw
    p_tr = base + pp.p_ewh_kw @ on + shed_kw.sum(axis=0)
    under = np.maximum(pp.p_min_kw - p_tr, 0.0)
    over = np.maximum(p_tr - pp.p_max_kw, 0.0)
    s = cuts.step_min
    lhs_min = shed_kw.sum(axis=0)[s] + under[s] + cuts.coef_min_kw * k_on[s]
    x = cuts.step_max
    lhs_max = cuts.coef_max_kw * k_on[x] - over[x]
    return bool(np.all(lhs_min >= cuts.rhs_min_kw - tol) and np.all(lhs_max <= cuts.rhs_max_kw + tol))


__all__ = ["RoundingCuts", "cuts_hold", "rounding_cuts"]
