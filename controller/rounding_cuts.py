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

from dataclasses import dataclass, field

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
    step_shed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    coef_shed_kw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rhs_shed_kw: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def size(self) -> int:
        """Number of cuts."""
        return int(self.step_min.size + self.step_max.size + self.step_shed.size)


def _empty() -> RoundingCuts:
    e = np.zeros(0)
    i = np.zeros(0, dtype=int)
    return RoundingCuts(i, e, e, i, e, e)


def shed_cuts(pp: Prepared, steps_min: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MIR cuts on the whole-group PV shedding (on_off groups of one forecast at the step).

    With ``M`` on_off groups of forecast ``pv`` each at step ``k``, ``m`` of them off, and everything else
    that raises the transformer power lumped into ``c = sum_g P_g B_g + ramp shed + under >= 0``, the row
    reads ``pv*m + c >= need``; with ``q = need/pv``, ``f = q - floor(q)`` every integer ``m`` satisfies
    ``c + pv*f*m >= pv*f*ceil(q)`` (valid for any EWH powers).

    Returns
    -------
    steps, coef_kw (per group off), rhs_kw : (C,) each.
    """
    idx = np.flatnonzero(pp.pv_on_off)
    km = np.flatnonzero(steps_min)
    if idx.size == 0 or km.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0), np.zeros(0)
    f_pv = pp.pv_kw[idx][:, km]
    same = np.all(np.abs(f_pv - f_pv[:1]) <= 1e-9, axis=0) & (f_pv[0] > 1e-6)
    km, pv = km[same], f_pv[0, same]
    need = pp.p_min_kw - (pp.p_load_kw[km] - pp.p_pv_kw[km])
    q = need / pv
    f = q - np.floor(q)
    keep = (f > MIN_FRACTION) & (f < 1 - MIN_FRACTION) & (q < idx.size) & (q > 0)
    km, pv, q, f = km[keep], pv[keep], q[keep], f[keep]
    return km, pv * f, pv * f * np.ceil(q)


def rounding_cuts(pp: Prepared, steps_max: np.ndarray, steps_min: np.ndarray) -> RoundingCuts:
    """MIR cuts at the steps where eq. (1) can bind.

    The heater-count cuts need equal EWH powers (none otherwise); the whole-group shedding cuts of
    :func:`shed_cuts` need on_off PV groups of one forecast at the step.

    Parameters
    ----------
    pp : prepared problem.
    steps_max, steps_min : (N,) bool steps at which the upper / lower limit can bind.
    """
    ks, cs, rs = shed_cuts(pp, steps_min)
    if pp.g == 0 or not np.allclose(pp.p_ewh_kw, pp.p_ewh_kw[0], rtol=0.0, atol=1e-9) or pp.p_ewh_kw[0] <= 0:
        e = np.zeros(0)
        i = np.zeros(0, dtype=int)
        return RoundingCuts(i, e, e, i, e, e, ks, cs, rs)
    p = float(pp.p_ewh_kw[0])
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
        step_shed=ks,
        coef_shed_kw=cs,
        rhs_shed_kw=rs,
    )


__all__ = ["RoundingCuts", "rounding_cuts", "shed_cuts"]
