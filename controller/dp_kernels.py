"""The loops of the EWH dynamic program (:mod:`controller.dp`) and of the count-bound propagation
(:mod:`controller.formulation`), in two implementations with the same results bit for bit:

- compiled with numba (``pvdr[fast]``; :data:`COMPILED` is then ``True``): plain loops over the count band
  only (the counts each step's bounds allow, about a tenth of all counts on a day's horizon), with the step
  costs computed where they are needed;
- numpy (always available): the step costs of every (step, group, count) as dense arrays, then one
  vectorised update per step over (group, count).

The numpy versions are the reference; the tests compare the two on random inputs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

numba: Any
try:
    import numba
except ImportError:  # the controller without the optional accelerator
    numba = None
#: Whether the compiled loops are in use.
COMPILED = numba is not None


class BandCosts(NamedTuple):
    """What the DP's step costs are made of, for G groups and N steps: the leading arguments of
    :func:`forward_band_loops` (in this order) and the argument of :func:`step_costs_numpy`.

    Attributes
    ----------
    on_cost : (G, N) cost of being on in step k [EUR].
    extra0, extra1 : (G, N) further cost of ending step k off / on [EUR].
    soc0_kwh, e_step_kwh : (G,) initial SoC and energy of one on-step [kWh].
    cum_draw_kwh : (G, N+1) cumulative draw [kWh].
    soft : (G,) bool, the group's SoC lower bound is soft.
    pen_eur_per_kwh : penalty of a soft SoC shortfall [EUR/kWh].
    lo, hi : (G, N+1) int64 count bounds.
    """

    on_cost: np.ndarray
    extra0: np.ndarray
    extra1: np.ndarray
    soc0_kwh: np.ndarray
    e_step_kwh: np.ndarray
    cum_draw_kwh: np.ndarray
    soft: np.ndarray
    pen_eur_per_kwh: float
    lo: np.ndarray
    hi: np.ndarray


def forward_band_loops(
    on_cost: np.ndarray,
    extra0: np.ndarray,
    extra1: np.ndarray,
    soc0_kwh: np.ndarray,
    e_step_kwh: np.ndarray,
    cum_draw_kwh: np.ndarray,
    soft: np.ndarray,
    pen_eur_per_kwh: float,
    lo: np.ndarray,
    hi: np.ndarray,
    csw: float,
    on_before: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The DP's forward pass over the count band ``lo[:, k+1] <= c <= hi[:, k+1]`` of each step.

    The leading arguments are the fields of :class:`BandCosts` (passed one by one, as numba compiles plain
    arrays); the soft SoC penalty ``pen_eur_per_kwh * max(-SoC, 0)`` with
    ``SoC = soc0_kwh + e_step_kwh * c - cum_draw_kwh[:, k+1]`` [kWh] is added where ``soft``;
    ``csw`` [EUR] per switch; ``on_before`` (g,) bool.
    Returns what :func:`forward_numpy` returns for the step costs of :func:`step_costs_numpy`: the values
    ``v`` (g, n+1, 2) at the horizon's end (``inf`` outside the band) and ``from_on`` (n, g, n+1, 2) bool,
    the latter only inside each step's band (the backtrack reads nothing else; ``False`` outside).
    """
    g, n = on_cost.shape[0], on_cost.shape[1]
    w = n + 1
    inf = np.inf
    v0 = np.full((g, w + 1), inf)  # value of count c (last state off) at v0[:, c + 1]
    v1 = np.full((g, w + 1), inf)
    from_on = np.zeros((n, g, w, 2), dtype=np.bool_)
    new0 = np.empty(w)
    new1 = np.empty(w)
    for i in range(g):
        if on_before[i]:
            v1[i, 1] = 0.0
        else:
            v0[i, 1] = 0.0
        pl, pu = 0, 0  # the band of the previous step (count 0 before the first)
        for k in range(n):
            lk = max(lo[i, k + 1], 0)
            uk = min(hi[i, k + 1], w - 1)
            a0 = extra0[i, k]
            a1 = on_cost[i, k] + extra1[i, k]
            for c in range(lk, uk + 1):
                off0 = v0[i, c + 1]
                off1 = v1[i, c + 1] + csw
                on1 = v1[i, c]
                on0 = v0[i, c] + csw
                from_on[k, i, c, 0] = off1 < off0
                from_on[k, i, c, 1] = on1 <= on0
                b0 = a0
                b1 = a1
                if soft[i]:
                    soc = soc0_kwh[i] + e_step_kwh[i] * c - cum_draw_kwh[i, k + 1]
                    pen = pen_eur_per_kwh * max(-soc, 0.0)
                    b0 = b0 + pen
                    b1 = b1 + pen
                new0[c] = min(off0, off1) + b0
                new1[c] = min(on0, on1) + b1
            for c in range(pl, pu + 1):
                v0[i, c + 1] = inf
                v1[i, c + 1] = inf
            for c in range(lk, uk + 1):
                v0[i, c + 1] = new0[c]
                v1[i, c + 1] = new1[c]
            pl, pu = lk, uk
    v = np.empty((g, w, 2))
    for i in range(g):
        for c in range(w):
            v[i, c, 0] = v0[i, c + 1]
            v[i, c, 1] = v1[i, c + 1]
    return v, from_on


def step_costs_numpy(costs: BandCosts) -> tuple[np.ndarray, np.ndarray]:
    """The step costs ``add0``, ``add1`` (n, g, n+1) [EUR] of ending step k off / on with count c that
    :func:`forward_band_loops` computes inside the band, ``inf`` outside it."""
    on_cost, extra0, extra1, soc0_kwh, e_step_kwh, cum_draw_kwh, soft, pen_eur_per_kwh, lo, hi = costs
    n = on_cost.shape[1]
    cc = np.arange(n + 1)[None, None, :]
    add0 = extra0.T[:, :, None]
    add1 = (on_cost + extra1).T[:, :, None]
    soc = soc0_kwh[None, :, None] + e_step_kwh[None, :, None] * cc - cum_draw_kwh[:, 1:].T[:, :, None]
    pen = np.where(soft[None, :, None], pen_eur_per_kwh * np.maximum(-soc, 0.0), 0.0)
    add0 = np.where(soft[None, :, None], add0 + pen, add0)
    add1 = np.where(soft[None, :, None], add1 + pen, add1)
    outside = (cc < lo[:, 1:].T[:, :, None]) | (cc > hi[:, 1:].T[:, :, None])
    return np.where(outside, np.inf, add0), np.where(outside, np.inf, add1)


def backtrack_loops(from_on: np.ndarray, c_end: np.ndarray, b_end: np.ndarray) -> np.ndarray:
    """The optimal plans (g, n) bool from the forward pass's ``from_on`` and each group's final count and
    state ``c_end``, ``b_end`` (g,) int."""
    n, g = from_on.shape[0], from_on.shape[1]
    on = np.zeros((g, n), dtype=np.bool_)
    for i in range(g):
        c, b = c_end[i], b_end[i]
        for k in range(n - 1, -1, -1):
            on[i, k] = b == 1
            prev_on = from_on[k, i, c, b]
            c -= b
            b = 1 if prev_on else 0
    return on


def propagate_loops(lo: np.ndarray, hi: np.ndarray) -> None:
    """Close (G, N+1) int64 count bounds under ``0 <= C[k+1] - C[k] <= 1``, in place (one forward and one
    backward pass)."""
    g, n1 = lo.shape
    for i in range(g):
        for k in range(1, n1):
            lo[i, k] = max(lo[i, k], lo[i, k - 1])
            hi[i, k] = min(hi[i, k], hi[i, k - 1] + 1)
        for k in range(n1 - 2, -1, -1):
            lo[i, k] = max(lo[i, k], lo[i, k + 1] - 1)
            hi[i, k] = min(hi[i, k], hi[i, k + 1])


def forward_numpy(
    add0: np.ndarray, add1: np.ndarray, csw: float, on_before: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The DP's forward pass over every count, one update per step over (group, count).

    ``add0``, ``add1`` (n, g, w) [EUR]: cost of ending step k off / on with count c (``inf`` outside the
    count bounds, broadcast over a length-1 last axis); ``csw`` [EUR] per switch; ``on_before`` (g,) bool.
    Returns the values ``v`` (g, w, 2) at the horizon's end (last state off / on) and ``from_on``
    (n, g, w, 2) bool: the optimum of (k, c, b) came from the state "on" (ties: off for b = 0, on for b = 1).
    """
    n, g = add0.shape[0], add0.shape[1]
    w = max(add0.shape[2], add1.shape[2], n + 1)
    inf = np.inf
    pad0 = np.full((g, w + 1), inf)
    pad1 = np.full((g, w + 1), inf)
    pad0[~on_before, 1] = 0.0
    pad1[on_before, 1] = 0.0
    from_on = np.zeros((n, g, w, 2), dtype=bool)
    same, less = slice(1, w + 1), slice(0, w)  # off keeps the count, on adds one
    off1 = np.empty((g, w))
    on0 = np.empty((g, w))
    for k in range(n):
        off0 = pad0[:, same]
        on1 = pad1[:, less]
        np.add(pad1[:, same], csw, out=off1)
        np.add(pad0[:, less], csw, out=on0)
        np.less(off1, off0, out=from_on[k, :, :, 0])  # ties stay with "off"
        np.less_equal(on1, on0, out=from_on[k, :, :, 1])  # ties stay with "on"
        np.minimum(on0, on1, out=on0)
        np.minimum(off0, off1, out=off1)
        np.add(off1, add0[k], out=pad0[:, same])
        np.add(on0, add1[k], out=pad1[:, same])
    return np.stack([pad0[:, same], pad1[:, same]], axis=2), from_on


def backtrack_numpy(from_on: np.ndarray, c_end: np.ndarray, b_end: np.ndarray) -> np.ndarray:
    """:func:`backtrack_loops` with numpy."""
    n, g = from_on.shape[0], from_on.shape[1]
    on = np.zeros((g, n), dtype=bool)
    r = np.arange(g)
    c, b = c_end.copy(), b_end.copy()
    for k in range(n - 1, -1, -1):
        on[:, k] = b
        prev_on = from_on[k, r, c, b]
        c = c - b
        b = prev_on.astype(np.int64)
    return on


def propagate_numpy(lo: np.ndarray, hi: np.ndarray) -> None:
    """:func:`propagate_loops` with numpy."""
    n1 = lo.shape[1]
    for k in range(1, n1):
        lo[:, k] = np.maximum(lo[:, k], lo[:, k - 1])
        hi[:, k] = np.minimum(hi[:, k], hi[:, k - 1] + 1)
    for k in range(n1 - 2, -1, -1):
        lo[:, k] = np.maximum(lo[:, k], lo[:, k + 1] - 1)
        hi[:, k] = np.minimum(hi[:, k], hi[:, k + 1])


def _compiled(fn: Callable[..., Any]) -> Callable[..., Any]:
    return numba.njit(cache=True, nogil=True)(fn)


#: The implementations in use: compiled where numba is installed, numpy otherwise.
if numba is not None:
    forward_band = _compiled(forward_band_loops)
    backtrack = _compiled(backtrack_loops)
    propagate = _compiled(propagate_loops)
else:
    forward_band = forward_band_loops  # plain Python: controller.dp runs the dense numpy pass instead
    backtrack, propagate = backtrack_numpy, propagate_numpy
