"""The plant's real-time guard: heaters first, PV only for what they cannot absorb (pure numpy).

The guard watches, every minute, what its limit (:data:`GUARD_LIMITS`, ``PlantConfig.guard_limit``) names
and acts within the minute, in the paper's order ("limiting the backflows ... by directly switching
flexible loads, and in extreme situations also some PV generation"):

``transformer``
    The transformer power: when the backflow passes the limit (``p_transformer_kw < p_min_kw``)

    1. **Heaters.** It switches on heaters that are off and not full, in the order ``GuardParams.order``
       (``farthest``: farther from the busbar first, ties emptiest; ``emptiest``: lowest state of charge as
       a share of the capacity first, ties farthest), until their expected absorption covers the deficit.
       A heater's absorption in a minute is its rated power, or less when the tank fills within the minute
       (the thermostat stops it, :mod:`plant_sim.devices.ewh`). The expected effect on the transformer
       power is the heaters' power times ``kappa``, the sensitivity of the transformer power to load
       (below 1 in backflow: every kW of load also lowers the feeder losses).
    2. **PV.** Whatever the heaters cannot absorb is shed from every PV unit in proportion to its output
       (:mod:`plant_sim.loop.plant`).

``feeder_heads`` and ``voltage``
    Linear rows (:class:`GuardRows`), each row's margin expressed as load at one bus [kW]: every outgoing
    feeder head's power (the sum of its buses' net load) minus its ``p_min_head_kw``, or every load bus's
    rise below ``v_rise_limit_pu - v_tol_pu`` (from the AC power flow of the minute) divided by its own
    LinDistFlow sensitivity ``R[k, k]``; the transformer's ``p_transformer_kw - p_min_kw`` is the last row.

    1. **Heaters** (:func:`switch_on_rows`) in descending sensitivity to the worst violated row (a rise:
       ``R[worst, j]``, ties emptiest; a head: that feeder's heaters, farthest first, ties emptiest),
       until sensitivity times absorbable power covers its deficit by :data:`COVER_MARGIN` more, then
       the next worst violated row.
    2. **PV** (:func:`shed_rows`) from the units most sensitive to the worst violated row first, units of
       equal sensitivity by the same share of their output (a head: that feeder's units in proportion);
       the plant checks the result with the AC power flow and sheds again where needed.

A guard heater stays on for at least ``min_on_min`` minutes and is then released, one heater per minute,
fullest first, only when the watched quantity without it would stay a margin inside the limit
(``release_margin_kw`` for the transformer and a head, the rise one reference heater of that power causes
for a bus). Together this is a hysteresis: a heater switched on for a spike is not switched off and on
again from minute to minute. The thermostat stops a guard heater whose tank is full; that releases it.
The guard never switches a heater off against the controller's command, so hot water is never short
because of it, and the thermostat keeps every tank within its capacity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Orders in which the transformer guard picks heaters.
GUARD_ORDERS = ("emptiest", "farthest")
#: The quantity the guard keeps within its limit (module docstring).
GUARD_LIMITS = ("transformer", "feeder_heads", "voltage")
#: Heaters are added until their estimated effect covers the deficit by this share more [-], so that
#: the exact power flow (which the estimate approximates to about 1 %) rarely leaves a rest for PV.
COVER_MARGIN = 0.05


@dataclass(frozen=True)
class GuardParams:
    """Settings of the real-time guard.

    Attributes
    ----------
    heaters_first : switch heaters before shedding PV (``False``: shed PV only) [-].
    min_on_min : shortest time a guard heater stays on [min].
    release_margin_kw : a guard heater is released only if the transformer power without it stays this
        far above ``p_min_kw`` [kW] (default: one reference heater, 4.5 kW).
    order : ``"emptiest"`` (lowest SoC share first) or ``"farthest"`` (farthest from the busbar first).
    tol_kw : the guard acts when the transformer power (or a feeder head's power) is below its limit
        minus ``tol_kw`` and brings it back to within ``tol_kw`` [kW].
    v_tol_pu : the voltage guard keeps every bus's rise at or below ``v_rise_limit_pu - v_tol_pu`` [p.u.].
    """

    heaters_first: bool = True
    min_on_min: int = 10
    release_margin_kw: float = 4.5
    order: str = "farthest"
    tol_kw: float = 0.01
    v_tol_pu: float = 1e-4

    def __post_init__(self) -> None:
        problems = []
        if self.order not in GUARD_ORDERS:
            problems.append(f"order must be one of {list(GUARD_ORDERS)}, got {self.order!r}")
        if not isinstance(self.min_on_min, int) or self.min_on_min < 1:
            problems.append(f"min_on_min must be an integer >= 1, got {self.min_on_min!r}")
        if not (np.isfinite(self.release_margin_kw) and self.release_margin_kw >= 0):
            problems.append(f"release_margin_kw must be >= 0, got {self.release_margin_kw!r}")
        if not (np.isfinite(self.tol_kw) and self.tol_kw > 0):
            problems.append(f"tol_kw must be > 0, got {self.tol_kw!r}")
        if not (np.isfinite(self.v_tol_pu) and 0 < self.v_tol_pu < 0.01):
            problems.append(f"v_tol_pu must be in (0, 0.01), got {self.v_tol_pu!r}")
        if problems:
            raise ValueError("; ".join(problems))


def absorbable_kw(
    soc_kwh: np.ndarray, draw_kwh: np.ndarray, capacity_kwh: np.ndarray, p_rated_kw: np.ndarray
) -> np.ndarray:
    """Power a heater can take in the next minute before its thermostat stops it, shape (n,) [kW].

    Parameters
    ----------
    soc_kwh : SoC at the start of the minute, shape (n,) [kWh].
    draw_kwh : hot-water draw in the minute, shape (n,) [kWh].
    capacity_kwh, p_rated_kw : per heater, shape (n,) [kWh], [kW].
    """
    room_kwh = np.maximum(capacity_kwh - soc_kwh + draw_kwh, 0.0)
    return np.minimum(p_rated_kw, room_kwh * 60.0)


def pick_order(
    soc_kwh: np.ndarray, capacity_kwh: np.ndarray, distance_km: np.ndarray, order: str
) -> np.ndarray:
    """Heater indices in the order the guard switches them on, shape (n,).

    Parameters
    ----------
    soc_kwh, capacity_kwh : per heater, shape (n,) [kWh].
    distance_km : cable distance of each heater's bus from the busbar, shape (n,) [km].
    order : one of :data:`GUARD_ORDERS`.
    """
    share = np.divide(soc_kwh, capacity_kwh, out=np.ones_like(soc_kwh), where=capacity_kwh > 0)
    if order == "emptiest":
        return np.lexsort((-distance_km, share))
    return np.lexsort((share, -distance_km))


def switch_on(
    deficit_kw: float,
    kappa: float,
    candidate: np.ndarray,
    absorb_kw: np.ndarray,
    order: np.ndarray,
) -> np.ndarray:
    """Heaters to switch on so that ``kappa * sum(absorb_kw)`` covers ``deficit_kw``, shape (n,) [bool].

    Takes candidates in ``order`` until ``(1 + COVER_MARGIN) * deficit_kw`` is covered or none is left
    (then all of them).

    Parameters
    ----------
    deficit_kw : ``p_min_kw - p_transformer_kw`` (> 0 when the guard must act) [kW].
    kappa : sensitivity of the transformer power to load in this minute [-].
    candidate : heaters that may be switched on (off, present, not full), shape (n,) [bool].
    absorb_kw : what each would take this minute, shape (n,) [kW].
    order : heater indices in switching order, shape (n,).
    """
    pick = np.zeros(candidate.shape, dtype=bool)
    if deficit_kw <= 0.0:
        return pick
    need = deficit_kw * (1.0 + COVER_MARGIN)
    got = 0.0
    for i in order:
        if not candidate[i] or absorb_kw[i] <= 0.0:
            continue
        pick[i] = True
        got += kappa * absorb_kw[i]
        if got >= need:
            break
    return pick


def release(
    surplus_kw: float,
    kappa: float,
    held: np.ndarray,
    held_min: np.ndarray,
    p_kw: np.ndarray,
    soc_kwh: np.ndarray,
    capacity_kwh: np.ndarray,
    params: GuardParams,
) -> np.ndarray:
    """At most one guard heater to release this minute, shape (n,) [bool].

    Parameters
    ----------
    surplus_kw : ``p_transformer_kw - p_min_kw`` with the held heaters on [kW].
    kappa : sensitivity of the transformer power to load [-].
    held : heaters on by the guard, shape (n,) [bool].
    held_min : minutes each has been held, shape (n,) [-].
    p_kw : each heater's power in the last minute, shape (n,) [kW].
    soc_kwh, capacity_kwh : shape (n,) [kWh].
    params : the guard's settings.
    """
    out = np.zeros(held.shape, dtype=bool)
    ready = np.flatnonzero(held & (held_min >= params.min_on_min))
    if ready.size == 0:
        return out
    share = np.divide(
        soc_kwh[ready], capacity_kwh[ready], out=np.ones(ready.size), where=capacity_kwh[ready] > 0
    )
    i = int(ready[np.argmax(share)])
    if surplus_kw - kappa * p_kw[i] >= params.release_margin_kw:
        out[i] = True
    return out


def load_sensitivity(p_transformer_kw: np.ndarray, p_loss_kw: np.ndarray) -> np.ndarray:
    """``d p_transformer / d load`` per minute for a feeder seen as one line, shape (T,) [-].

    With ``p_transformer = p_net + loss`` and ``loss ~ R p_net**2 / V**2``, the sensitivity is
    ``1 + 2 loss / p_net``: below 1 in backflow (load lowers the losses), above 1 in import. Clipped to
    [0.5, 1.5] to stay a sensible estimate on odd minutes.

    Parameters
    ----------
    p_transformer_kw, p_loss_kw : shape (T,) [kW].
    """
    p_net = np.asarray(p_transformer_kw, dtype=float) - np.asarray(p_loss_kw, dtype=float)
    k = 1.0 + np.divide(
        2.0 * np.asarray(p_loss_kw, dtype=float), p_net, out=np.zeros_like(p_net), where=np.abs(p_net) > 1e-6
    )
    return np.clip(k, 0.5, 1.5)


# ------------------------------------------------------------------------------- the network guard's rows
@dataclass(frozen=True, eq=False)
class GuardRows:
    """The linear rows a ``feeder_heads`` or ``voltage`` guard keeps non-negative, all in kW.

    Row k's margin is how far its quantity is inside the guard's target, expressed as load at one bus
    [kW] (``>= 0``: within). A feeder head's row: its power minus its ``p_min_head_kw``. A bus's rise row:
    ``(v_rise_limit_pu - v_tol_pu - rise) / R[k, k]``, the load at that bus that would bring its rise to the
    target. The last row is the transformer's: ``p_transformer_kw - p_min_kw``. One more kW of load at
    bus j (a heater switched on, PV shed) raises margin k by about ``sens[k, j]`` (heads: exactly; rises:
    the LinDistFlow estimate ``R[k, j] / R[k, k]``; transformer: 1, the losses left out).

    Attributes
    ----------
    sens : d margin / d load, shape (K, n) [kW/kW], in [0, 1].
    act_below : the guard acts on row k when its margin is below ``act_below[k]`` (``-tol_kw`` for a head
        and the transformer, 0 for a rise, whose target already lies ``v_tol_pu`` inside the limit),
        shape (K,) [kW].
    shed_cover : the PV shed covers row k's deficit by ``shed_cover[k]`` more, shape (K,) [-] (0 where the
        row is exact or the losses shrink a shed's effect only slightly).
    tie_distance : heaters of equal sensitivity to row k: farther from the busbar first, then emptiest
        (``True``), or emptiest first, shape (K,) [bool].
    """

    sens: np.ndarray
    act_below: np.ndarray
    shed_cover: np.ndarray
    tie_distance: np.ndarray

    @property
    def n_rows(self) -> int:
        return int(self.sens.shape[0])


def _with_transformer(sens: np.ndarray, act_below: float, shed_cover: float, tie: bool, tol_kw: float):
    """``sens`` (K, n) and the row settings, with the transformer's row appended."""
    n_rows, n = sens.shape
    return GuardRows(
        sens=np.vstack([sens, np.ones((1, n))]),
        act_below=np.append(np.full(n_rows, act_below), -float(tol_kw)),
        shed_cover=np.append(np.full(n_rows, shed_cover), 0.0),
        tie_distance=np.append(np.full(n_rows, tie), True),
    )


def head_rows(bus_feeder: np.ndarray, tol_kw: float) -> GuardRows:
    """The rows of a ``feeder_heads`` guard: one per outgoing feeder (its buses' load at 1 kW/kW), then
    the transformer's.

    Parameters
    ----------
    bus_feeder : outgoing feeder (0, 1, ...) of each load bus, shape (n,).
    tol_kw : :attr:`GuardParams.tol_kw` [kW].
    """
    f = np.asarray(bus_feeder, dtype=np.int64)
    sens = (np.arange(int(f.max()) + 1)[:, None] == f[None, :]).astype(float)
    return _with_transformer(sens, -float(tol_kw), 0.0, True, tol_kw)


def voltage_rows(v_sens_pu_per_kw: np.ndarray, tol_kw: float) -> GuardRows:
    """The rows of a ``voltage`` guard: one per load bus (``R[k, :] / R[k, k]``), then the transformer's.

    Parameters
    ----------
    v_sens_pu_per_kw : LinDistFlow rise ``R`` at each load bus (rows) per kW injected at each load bus
        (columns), shape (n, n) [p.u./kW], positive diagonal
        (:func:`plant_sim.grid.network_model.rise_sensitivity_pu_per_kw`).
    tol_kw : :attr:`GuardParams.tol_kw` [kW] (the transformer's row).
    """
    r = np.asarray(v_sens_pu_per_kw, dtype=float)
    return _with_transformer(r / np.diag(r)[:, None], 0.0, COVER_MARGIN, False, tol_kw)


def sensitivity_order(sens: np.ndarray, share: np.ndarray, distance_km: np.ndarray | None) -> np.ndarray:
    """Indices by descending ``sens``; ties: farther first (if ``distance_km`` is given), then lowest
    ``share``, shape (n,).

    Parameters
    ----------
    sens : sensitivity of the worst row to each bus's load, shape (n,) [kW/kW] or [p.u./kW].
    share : heater SoC as a share of its capacity, shape (n,) [-].
    distance_km : cable distance of each bus from the busbar, shape (n,) [km], or ``None``.
    """
    if distance_km is None:
        return np.lexsort((share, -sens))
    return np.lexsort((share, -distance_km, -sens))


def switch_on_rows(
    margin: np.ndarray,
    rows: GuardRows,
    candidate: np.ndarray,
    absorb_kw: np.ndarray,
    share: np.ndarray,
    distance_km: np.ndarray,
) -> np.ndarray:
    """Heaters to switch on so that every violated row's estimated margin is covered, shape (n,) [bool].

    Takes the worst row (lowest margin of those below their ``rows.act_below``), adds candidates in
    :func:`sensitivity_order` of that row until ``sens * absorb_kw`` covers its deficit by
    :data:`COVER_MARGIN` more, updates every row's margin by the heaters' estimated effect and goes on
    with the next worst violated row; a row no candidate affects is left (PV covers it).

    Parameters
    ----------
    margin : estimated margin of each row this minute, shape (K,) [kW].
    rows : the guard's rows.
    candidate : heaters that may be switched on (off, present, not full), shape (n,) [bool].
    absorb_kw : what each would take this minute, shape (n,) [kW].
    share : heater SoC as a share of its capacity, shape (n,) [-].
    distance_km : cable distance of each bus from the busbar, shape (n,) [km].
    """
    margin = np.asarray(margin, dtype=float).copy()
    pick = np.zeros(candidate.shape, dtype=bool)
    free = candidate & (absorb_kw > 0.0)
    hopeless = np.zeros(margin.shape, dtype=bool)
    for _ in range(2 * rows.n_rows):  # a row is picked at most twice (then covered or hopeless)
        viol = (margin < rows.act_below) & ~hopeless
        if not viol.any() or not free.any():
            break
        k = int(np.flatnonzero(viol)[np.argmin(margin[viol])])
        s = rows.sens[k]
        if not np.any(free & (s > 0.0)):
            hopeless[k] = True
            continue
        need = -margin[k] * (1.0 + COVER_MARGIN)
        got = 0.0
        for i in sensitivity_order(s, share, distance_km if rows.tie_distance[k] else None):
            if not free[i] or s[i] <= 0.0:
                continue
            pick[i], free[i] = True, False
            got += s[i] * absorb_kw[i]
            margin += rows.sens[:, i] * absorb_kw[i]
            if got >= need:
                break
    return pick


def release_rows(
    margin: np.ndarray,
    rows: GuardRows,
    held: np.ndarray,
    held_min: np.ndarray,
    p_kw: np.ndarray,
    soc_kwh: np.ndarray,
    capacity_kwh: np.ndarray,
    params: GuardParams,
) -> np.ndarray:
    """At most one guard heater to release this minute, shape (n,) [bool].

    The fullest heater held for at least ``min_on_min`` is released if every row it affects keeps, without
    it, a margin of what ``release_margin_kw`` more at its bus would cause (a head: ``release_margin_kw``;
    a bus's rise: the rise one reference heater at the heater's bus causes there).

    Parameters
    ----------
    margin : margin of each row with the held heaters on, shape (K,) [kW].
    rows : the guard's rows.
    held, held_min, p_kw, soc_kwh, capacity_kwh, params : as :func:`release`.
    """
    out = np.zeros(held.shape, dtype=bool)
    ready = np.flatnonzero(held & (held_min >= params.min_on_min))
    if ready.size == 0:
        return out
    share = np.divide(
        soc_kwh[ready], capacity_kwh[ready], out=np.ones(ready.size), where=capacity_kwh[ready] > 0
    )
    i = int(ready[np.argmax(share)])
    s = rows.sens[:, i]
    hit = s > 0.0
    if np.all(margin[hit] - s[hit] * (p_kw[i] + params.release_margin_kw) >= 0.0):
        out[i] = True
    return out


def shed_rows(margin: np.ndarray, rows: GuardRows, pv_kw: np.ndarray) -> np.ndarray:
    """PV to shed so that every violated row's estimated margin is covered, shape (n,) [kW].

    Takes the worst violated row and sheds from the PV units most sensitive to it first; units of equal
    sensitivity give the same share of their output (for a feeder head: every unit of that feeder in
    proportion to its output; for the transformer: every unit). The shed covers the deficit by
    ``rows.shed_cover[k]`` more; the next worst
    violated row follows with the margins updated. A row no unit with output affects is left.

    Parameters
    ----------
    margin : margin of each row, shape (K,) [kW].
    rows : the guard's rows.
    pv_kw : each unit's output this minute, shape (n,) [kW].
    """
    margin = np.asarray(margin, dtype=float).copy()
    left = np.asarray(pv_kw, dtype=float).copy()
    hopeless = np.zeros(margin.shape, dtype=bool)
    for _ in range(2 * rows.n_rows):  # a row is picked at most twice (then covered or hopeless)
        viol = (margin < rows.act_below) & ~hopeless
        if not viol.any():
            break
        k = int(np.flatnonzero(viol)[np.argmin(margin[viol])])
        s = rows.sens[k]
        units = (left > 0.0) & (s > 0.0)
        if not units.any():
            hopeless[k] = True
            continue
        need = -margin[k] * (1.0 + rows.shed_cover[k])
        for level in np.unique(s[units])[::-1]:
            tier = units & (s == level)
            effect = level * left[tier].sum()
            frac = min(1.0, need / effect)
            take = left[tier] * frac
            left[tier] -= take
            margin += rows.sens[:, tier] @ take
            need -= level * take.sum()
            if frac < 1.0:
                break
    return np.asarray(pv_kw, dtype=float) - left
