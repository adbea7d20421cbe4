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

With whole-group (on_off) PV shedding the lower limit couples two integers per step, the heater count
``K`` and the number ``m`` of PV groups off; :func:`hull_cuts` gives the facets of the convex hull of
that two-integer set (the one-integer MIR cuts are its projections, much weaker when both matter).
Groups whose forecasts differ (every bus its own PV) enter by a relaxation: a class of on_off groups
whose forecasts at the step are at most ``v`` sheds at most ``v * m`` with ``m`` of them off, so the
two-integer set with the common value ``v`` holds for every plan (:func:`hull_class`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from controller.formulation import Prepared

#: Smallest fractional part [-] for which a cut is made (below it the row is integral already).
MIN_FRACTION = 1e-6
#: Forecast below which an on_off group counts as producing nothing [kW].
PV_EPS_KW = 1e-6
#: Two-integer cut families per step at most: the classes of the largest forecast values.
MAX_HULL_CLASSES = 3


def hull_class(pv_kw: np.ndarray, on_off: np.ndarray, value_kw: np.ndarray) -> np.ndarray:
    """Members of each two-integer cut's class: on_off groups producing at most the cut's value.

    Parameters
    ----------
    pv_kw : (S, C) forecast of every PV group at each cut's step [kW].
    on_off : (S,) bool, whole-group (on_off) PV groups.
    value_kw : (C,) the cut's class value ``v`` [kW] (:attr:`RoundingCuts.pv_hull_kw`).

    Returns
    -------
    numpy.ndarray
        (S, C) bool.
    """
    v = np.asarray(value_kw, dtype=float)[None, :]
    f = np.asarray(pv_kw, dtype=float)
    return np.asarray(on_off, dtype=bool)[:, None] & (f > PV_EPS_KW) & (f <= v + 1e-12 * np.maximum(v, 1.0))


@dataclass(frozen=True)
class RoundingCuts:
    """Cuts of one problem, each on one step.

    Attributes
    ----------
    step_min, step_max : (Cm,), (Cx,) int, steps of the lower / upper limit cuts.
    coef_min_kw, coef_max_kw : (Cm,), (Cx,) coefficient of each group's on-state [kW] (``P*f``, ``P*(1-f)``).
    rhs_min_kw : (Cm,) right-hand side of ``shed + under + coef*K >= rhs`` [kW].
    rhs_max_kw : (Cx,) right-hand side of ``coef*K - over <= rhs`` [kW].
    step_shed, coef_shed_kw, rhs_shed_kw : (Cs,) cuts of :func:`shed_cuts`.
    step_hull : (Ch,) int, steps of the two-integer cuts of :func:`hull_cuts`.
    pv_hull_kw : (Ch,) the cut's class value ``v`` [kW]: its class is the on_off groups whose forecast at
        the step lies in ``(0, v]`` (:func:`hull_class`).
    coef_hull_on_kw, coef_hull_off_kw : (Ch,) coefficient per heater on / per group of the class off [kW].
    rhs_hull_kw : (Ch,) right-hand side of
        ``coef_on*K + coef_off*m + ramp shed + other on_off shed + under >= rhs`` [kW].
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
    step_hull: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    pv_hull_kw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    coef_hull_on_kw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    coef_hull_off_kw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rhs_hull_kw: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def size(self) -> int:
        """Number of cuts."""
        return int(self.step_min.size + self.step_max.size + self.step_shed.size + self.step_hull.size)


def shed_cuts(pp: Prepared, steps_min: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MIR cuts on the whole-group PV shedding of the on_off groups.

    With ``M`` on_off groups at step ``k``, ``m`` of them off, the largest forecast among them ``pv`` (each
    group off sheds at most ``pv``), and everything else that raises the transformer power lumped into
    ``c = sum_g P_g B_g + ramp shed + under >= 0``, every plan satisfies ``pv*m + c >= need``; with
    ``q = need/pv``, ``f = q - floor(q)`` every integer ``m`` satisfies ``c + pv*f*m >= pv*f*ceil(q)``
    (valid for any EWH powers; exact when the groups' forecasts are equal).

    Returns
    -------
    steps, coef_kw (per group off), rhs_kw : (C,) each.
    """
    idx = np.flatnonzero(pp.pv_on_off)
    km = np.flatnonzero(steps_min)
    if idx.size == 0 or km.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0), np.zeros(0)
    f_pv = pp.pv_kw[idx][:, km]
    pv = f_pv.max(axis=0)
    some = pv > PV_EPS_KW
    km, pv = km[some], pv[some]
    need = pp.p_min_kw - (pp.p_load_kw[km] - pp.p_pv_kw[km])
    q = need / pv
    f = q - np.floor(q)
    keep = (f > MIN_FRACTION) & (f < 1 - MIN_FRACTION) & (q < idx.size) & (q > 0)
    km, pv, q, f = km[keep], pv[keep], q[keep], f[keep]
    return km, pv * f, pv * f * np.ceil(q)


def envelope_facets(
    p_kw: float, n_on: int, pv_kw: float, n_off: int, need_kw: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Facets ``a*K + b*m + w >= c`` of the convex hull of the two-integer knapsack set
    ``{(K, m, w): K in 0..n_on, m in 0..n_off integer, w >= 0, p*K + pv*m + w >= need}``.

    The hull is the epigraph of the convex envelope of ``phi(K, m) = max(0, need - p*K - pv*m)`` over the
    integer box; its lower facets are read off the 3-D convex hull of the points ``(K, m, phi)`` (lifted by
    vertical copies). Each right-hand side is then recomputed exactly as ``min over the box of
    phi + a*K + b*m``, so every returned cut is valid whatever the rounding of the hull computation. The
    row itself and ``w >= 0`` are left out.

    Parameters
    ----------
    p_kw : power per heater on [kW]; n_on : number of heaters [-].
    pv_kw : forecast per PV group off [kW]; n_off : number of such groups [-].
    need_kw : power the heaters, shedding and slack must add [kW].

    Returns
    -------
    a, b, c : (F,) each [kW per heater, kW per group, kW].
    """
    kk, mm, doubled = _grid(n_on, n_off)
    phi = np.maximum(need_kw - p_kw * kk - pv_kw * mm, 0.0)
    pts = doubled.copy()
    pts[: kk.size, 2] = phi
    pts[kk.size :, 2] = phi + max(need_kw, 1.0)
    empty = np.zeros(0)
    try:
        eq = ConvexHull(pts).equations  # normal . x + offset <= 0 inside
    except (QhullError, ValueError):
        return empty, empty, empty
    low = eq[:, 2] < -1e-9
    # facets of one plane appear once per triangle: keep one copy (a, b rounded to 1e-12)
    ab = np.round(eq[low, :2] / eq[low, 2:3], 12)
    ab = ab[np.unique(ab[:, 0] + 1j * ab[:, 1], return_index=True)[1]]
    c = (phi[None, :] + ab[:, :1] * kk[None, :] + ab[:, 1:] * mm[None, :]).min(axis=1)
    scale = max(abs(need_kw), 1.0)
    trivial = (np.abs(ab[:, 0]) <= 1e-9 * scale) & (np.abs(ab[:, 1]) <= 1e-9 * scale)
    row = (np.abs(ab[:, 0] - p_kw) <= 1e-9 * scale) & (np.abs(ab[:, 1] - pv_kw) <= 1e-9 * scale)
    keep = ~trivial & ~row & (c > 1e-9 * scale)
    return ab[keep, 0], ab[keep, 1], c[keep] - 1e-9 * scale


@functools.lru_cache(maxsize=256)
def _grid(n_on: int, n_off: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The integer box of :func:`envelope_facets`: ``K`` and ``m`` of its points, (P,) each, and the
    (2P, 3) point array with ``K`` and ``m`` in its first two columns (twice, the third column free).

    Cached and shared: callers copy the point array before writing to it."""
    kk, mm = np.meshgrid(np.arange(n_on + 1.0), np.arange(n_off + 1.0), indexing="ij")
    kk, mm = kk.ravel(), mm.ravel()
    pts = np.zeros((2 * kk.size, 3))
    pts[:, 0] = np.concatenate([kk, kk])
    pts[:, 1] = np.concatenate([mm, mm])
    for a in (kk, mm, pts):
        a.setflags(write=False)
    return kk, mm, pts


def hull_cuts(pp: Prepared, steps_min: np.ndarray) -> tuple[np.ndarray, ...]:
    """Two-integer cuts on the lower limit of eq. (1) with equal EWH powers and whole-group shedding.

    At a step ``k`` with ``need = p_min - (load - pv) > 0``, the heater count ``K`` (power ``P`` each) and
    the number ``m`` of the on_off groups of a class (forecast at the step in ``(0, v]``, :func:`hull_class`)
    that are off satisfy ``P*K + v*m + w >= need`` with ``w = ramp shed + other on_off shed + under >= 0``
    (each group of the class sheds at most ``v``). Every facet ``a*K + b*m + w >= c`` of the convex hull of
    that set (:func:`envelope_facets`) holds for every integer plan; the LP of the coupled problem
    otherwise mixes fractional heaters and fractional groups off. One family per step and class value,
    for the :data:`MAX_HULL_CLASSES` largest distinct forecast values of the on_off groups.

    Returns
    -------
    steps, pv_kw, coef_on_kw, coef_off_kw, rhs_kw : (C,) each (see :class:`RoundingCuts`).
    """
    idx = np.flatnonzero(pp.pv_on_off)
    km = np.flatnonzero(steps_min)
    out: list[list[float]] = [[], [], [], [], []]
    equal = pp.g > 0 and np.allclose(pp.p_ewh_kw, pp.p_ewh_kw[0], rtol=0.0, atol=1e-9)
    if idx.size == 0 or km.size == 0 or not equal or pp.p_ewh_kw[0] <= 0:
        return tuple(np.asarray(o, dtype=int if i == 0 else float) for i, o in enumerate(out))
    p = float(pp.p_ewh_kw[0])
    need = pp.p_min_kw - (pp.p_load_kw - pp.p_pv_kw)
    for k in km:
        if need[k] <= 0:
            continue
        f = pp.pv_kw[idx, k]
        for v in np.unique(f[f > PV_EPS_KW])[::-1][:MAX_HULL_CLASSES]:
            n_off = int(np.sum((f > PV_EPS_KW) & (f <= v)))
            a, b, c = envelope_facets(p, pp.g, float(v), n_off, float(need[k]))
            for col, val in zip(out, (np.full(a.size, k), np.full(a.size, v), a, b, c), strict=True):
                col.extend(val.tolist())
    return tuple(np.asarray(o, dtype=int if i == 0 else float) for i, o in enumerate(out))


def rounding_cuts(pp: Prepared, steps_max: np.ndarray, steps_min: np.ndarray) -> RoundingCuts:
    """MIR cuts at the steps where eq. (1) can bind.

    The heater-count cuts and the two-integer cuts of :func:`hull_cuts` need equal EWH powers (none
    otherwise); the whole-group shedding cuts of :func:`shed_cuts` need on_off PV groups.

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
    kh, vh, ah, bh, ch = hull_cuts(pp, steps_min)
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
        step_hull=kh,
        pv_hull_kw=vh,
        coef_hull_on_kw=ah,
        coef_hull_off_kw=bh,
        rhs_hull_kw=ch,
    )


@dataclass(frozen=True)
class RowCuts:
    """MIR cuts on grid-row sides whose heaters all have the same coefficient (:func:`row_rounding_cuts`).

    Cut ``c`` on row ``row[c]`` at step ``step[c]``, in the model's terms (``shed`` per PV group, the row's
    slacks)::

        coef_kw[c] * sum_{g in row} B[g, k] + sum_{s: e[c, s] > 0} e[c, s] shed[s, k] + slack >= rhs[c]

    with ``e = -coef_pv[row]`` and ``slack = under`` on a lower side (``upper_side`` False),
    ``e = coef_pv[row]`` and ``slack = over`` on an upper side.

    Attributes
    ----------
    row, step : (C,) int.
    upper_side : (C,) bool.
    coef_kw, rhs : (C,) [row unit].
    members : (R, G) bool, the heaters of each row (nonzero coefficient).
    """

    row: np.ndarray
    step: np.ndarray
    upper_side: np.ndarray
    coef_kw: np.ndarray
    rhs: np.ndarray
    members: np.ndarray

    @property
    def size(self) -> int:
        """Number of cuts."""
        return int(self.row.size)

    def shed_coef(self, c: int, pv_coef: np.ndarray) -> np.ndarray:
        """(S,) coefficient ``e`` of each PV group's shedding in cut ``c`` (0 where dropped);
        ``pv_coef`` is the rows' (R, S) ``coef_pv_per_kw``."""
        e = pv_coef[self.row[c]] if self.upper_side[c] else -pv_coef[self.row[c]]
        return np.maximum(e, 0.0)


def row_rounding_cuts(pp: Prepared, upper: np.ndarray, lower: np.ndarray) -> RowCuts:
    """MIR cuts on the grid-row sides ``upper`` / ``lower`` (R, N) whose heaters share one coefficient.

    A side written as ``>=`` (an upper side negated) reads ``alpha * K + W+ - W- >= need`` with the count
    ``K`` of the row's heaters on (each with the same coefficient ``alpha = coef_ewh * P``, row unit), the
    shedding and slack terms of positive coefficient ``W+ >= 0`` and the others ``W- >= 0``. Dropping
    ``W-`` is a relaxation (it only lowers the left side). With ``q = need / alpha``, ``f = q - floor(q)``:

    - ``alpha > 0``: every integer ``K`` satisfies ``alpha f K + W+ >= alpha f ceil(q)`` (the MIR cut of the
      lower limit of eq. (1), :func:`rounding_cuts`);
    - ``alpha < 0`` (``|alpha| K - W+ <= -need``, ``q = -need / |alpha|``): every integer ``K`` satisfies
      ``|alpha| (1 - f) K - W+ <= |alpha| (1 - f) floor(q)`` (the cut of the upper limit of eq. (1)).

    Both hold for every integer plan whatever the other rows (the argument is the one for eq. (1) with
    ``W+`` in place of the shedding and slack). A feeder-head row (every heater of the feeder with
    coefficient 1) gets them at every step where a side can bind; voltage rows with unequal coefficients
    get none. A cut is made only where it is not redundant (``0 < f < 1``, ``0 <= q <`` the row's heaters).
    """
    rw = pp.rows
    a = rw.coef_ewh_per_kw * pp.p_ewh_kw[None, :]
    members = a != 0.0
    out: list[list[float]] = [[], [], [], [], []]
    base = rw.constant + rw.coef_pv_per_kw @ pp.pv_kw if pp.s else rw.constant
    for r in range(rw.n_rows):
        al = a[r, members[r]]
        if al.size == 0 or not np.allclose(al, al[0], rtol=1e-12, atol=0.0):
            continue
        m = al.size
        for is_upper, mask, limit in ((False, lower[r], rw.lower[r]), (True, upper[r], rw.upper[r])):
            if not np.isfinite(limit) or not mask.any():
                continue
            ks = np.flatnonzero(mask)
            sign = -1.0 if is_upper else 1.0
            alpha = sign * float(al[0])
            need = sign * (limit - base[r, ks])
            q = need / abs(alpha)
            if alpha < 0:
                q = -q
            f = q - np.floor(q)
            keep = (f > MIN_FRACTION) & (f < 1 - MIN_FRACTION) & (q < m) & (q >= 0)
            ks, q, f = ks[keep], q[keep], f[keep]
            if alpha > 0:
                coef, rhs = alpha * f, alpha * f * np.ceil(q)
            else:
                coef, rhs = alpha * (1 - f), alpha * (1 - f) * np.floor(q)
            for col, val in zip(
                out, (np.full(ks.size, r), ks, np.full(ks.size, float(is_upper)), coef, rhs), strict=True
            ):
                col.extend(np.asarray(val, dtype=float).tolist())
    return RowCuts(
        row=np.asarray(out[0], dtype=int),
        step=np.asarray(out[1], dtype=int),
        upper_side=np.asarray(out[2], dtype=float) > 0.5,
        coef_kw=np.asarray(out[3], dtype=float),
        rhs=np.asarray(out[4], dtype=float),
        members=members,
    )


__all__ = [
    "RoundingCuts",
    "RowCuts",
    "envelope_facets",
    "hull_class",
    "hull_cuts",
    "rounding_cuts",
    "row_rounding_cuts",
    "shed_cuts",
]
