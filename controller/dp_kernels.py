"""The loops of the EWH dynamic program (:mod:`controller.dp`) and of the count-bound propagation
(:mod:`controller.formulation`), in two implementations with the same results bit for bit:

- compiled with numba (``pvdr[fast]``; :data:`COMPILED` is then ``True``): plain loops, about 10 x faster
  on the controller's problems;
- numpy (always available): one vectorised update per step over (group, count).

The numpy versions are the reference; the tests compare the two on random inputs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

numba: Any
try:
    import numba
except ImportError:  # the controller without the optional accelerator
    numba = None
#: Whether the compiled loops are in use.
COMPILED = numba is not None


def forward_loops(
    add0: np.ndarray, add1: np.ndarray, csw: float, on_before: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The DP's forward pass.

    ``add0``, ``add1`` (n, g, w) [EUR]: cost of ending step k off / on with count c (``inf`` outside the
    count bounds, broadcast over a length-1 last axis); ``csw`` [EUR] per switch; ``on_before`` (g,) bool.
    Returns the values ``v`` (g, w, 2) at the horizon's end (last state off / on) and ``from_on``
    (n, g, w, 2) bool: the optimum of (k, c, b) came from the state "on" (ties: off for b = 0, on for b = 1).
    """
    n, g = add0.shape[0], add0.shape[1]
    w = max(add0.shape[2], add1.shape[2], n + 1)
    inf = np.inf
    v0 = np.full((g, w + 1), inf)  # value of count c (last state off) at v0[:, c + 1]
    v1 = np.full((g, w + 1), inf)
    for i in range(g):
        if on_before[i]:
            v1[i, 1] = 0.0
        else:
            v0[i, 1] = 0.0
    from_on = np.zeros((n, g, w, 2), dtype=np.bool_)
    new0 = np.empty(w)
    new1 = np.empty(w)
    w0, w1 = add0.shape[2], add1.shape[2]
    for k in range(n):
        for i in range(g):
            for c in range(w):
                off0 = v0[i, c + 1]
                off1 = v1[i, c + 1] + csw
                on1 = v1[i, c]
                on0 = v0[i, c] + csw
                from_on[k, i, c, 0] = off1 < off0
                from_on[k, i, c, 1] = on1 <= on0
                new0[c] = min(off0, off1) + add0[k, i, c if w0 > 1 else 0]
                new1[c] = min(on0, on1) + add1[k, i, c if w1 > 1 else 0]
            for c in range(w):
                v0[i, c + 1] = new0[c]
                v1[i, c + 1] = new1[c]
    v = np.empty((g, w, 2))
    for i in range(g):
        for c in range(w):
            v[i, c, 0] = v0[i, c + 1]
            v[i, c, 1] = v1[i, c + 1]
    return v, from_on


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
    """:func:`forward_loops` with numpy: one update per step over (group, count), the same results
    (``add0``, ``add1`` of full shape (n, g, w))."""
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
    forward = _compiled(forward_loops)
    backtrack = _compiled(backtrack_loops)
    propagate = _compiled(propagate_loops)
else:
    forward, backtrack, propagate = forward_numpy, backtrack_numpy, propagate_numpy
