"""The backflow limit ``p_min_kw`` derived from the feeder, not tuned (paper Discussion).

Method (docs/decisions.md #5): simulate typical years at several evenly distributed PV penetrations with
the heaters on the no-DR (load-correlation) schedule, pair every minute's transformer power with its
highest node-voltage rise, and take the least negative transformer power of any minute whose rise exceeded
the limit. Every minute whose transformer power stayed above that value also stayed within the
voltage-rise limit in all simulated years. With a quantile ``q > 0`` a share ``q`` of the violating
minutes may lie above the limit (a less conservative limit; the default 0 is the safe one).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from plant_sim.grid.powerflow import PowerFlowEngine, PowerFlowResult

#: Backflow limit of the reference feeder and year per PV minute model [kW], derived by
#: ``pvdr feeder-report --pv-minute-model MODEL`` (safe: quantile 0; docs/decisions.md #5). The default of
#: ``pvdr simulate`` and ``pvdr demo``; the reproduction derives its own.
REFERENCE_P_MIN_KW: dict[str, float] = {"wvm": -86.0, "point_sensor": -152.0, "interpolated": -155.0}


@dataclass(frozen=True)
class BackflowLimit:
    """Result of the derivation.

    Attributes
    ----------
    p_min_kw : backflow limit [kW] (negative: power flowing back into the MV grid).
    n_minutes : minutes pooled over all simulated years [-].
    n_violating_minutes : minutes whose rise exceeded the limit [-].
    p_transformer_min_kw : most negative transformer power seen in the pooled minutes [kW].
    quantile : share of the violating minutes allowed above ``p_min_kw`` [-].
    n_violating_above : violating minutes whose transformer power lies above ``p_min_kw`` [-].
    """

    p_min_kw: float
    n_minutes: int
    n_violating_minutes: int
    p_transformer_min_kw: float
    quantile: float = 0.0
    n_violating_above: int = 0


def backflow_limit_from_samples(
    p_transformer_kw: np.ndarray,
    v_rise_max_pu: np.ndarray,
    v_rise_limit_pu: float = 0.03,
    resolution_kw: float = 1.0,
    quantile: float = 0.0,
) -> BackflowLimit:
    """Derive ``p_min_kw`` from pooled (transformer power, highest rise) pairs.

    Parameters
    ----------
    p_transformer_kw : (T,) transformer power per minute, positive = import [kW].
    v_rise_max_pu : (T,) highest node voltage minus busbar voltage per minute [p.u.].
    v_rise_limit_pu : voltage-rise limit [p.u.] (DACHCZ: 0.03).
    resolution_kw : the limit is rounded towards zero (the safe side) to this resolution [kW].
    quantile : share of the violating minutes allowed above the limit, in ``[0, 1)`` [-]; 0 (default):
        none, the safe limit.

    Returns
    -------
    BackflowLimit
        ``p_min_kw`` is the least negative transformer power among violating minutes (``quantile = 0``) or
        their ``1 - quantile`` quantile, rounded towards zero.

    Raises
    ------
    ValueError
        If the arrays differ in shape, contain NaN, or no minute violates the limit (then the simulated
        penetrations were too low to find the limit: simulate higher ones).
    """
    if not 0.0 <= quantile < 1.0:
        raise ValueError(f"quantile must be in [0, 1), got {quantile!r}")
    p = np.asarray(p_transformer_kw, dtype=float).ravel()
    r = np.asarray(v_rise_max_pu, dtype=float).ravel()
    if p.shape != r.shape:
        raise ValueError(f"p_transformer_kw has {p.size} values, v_rise_max_pu {r.size}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(r))):
        raise ValueError("p_transformer_kw and v_rise_max_pu must be finite")
    violating = r > v_rise_limit_pu
    if not np.any(violating):
        raise ValueError(
            f"no minute exceeds the {v_rise_limit_pu:g} p.u. rise limit: simulate higher PV penetrations"
        )
    p_bad = p[violating]
    p_limit = float(p_bad.max()) if quantile == 0.0 else float(np.quantile(p_bad, 1.0 - quantile))
    # Round towards zero (less negative = safer), to the stated resolution.
    p_min = -np.floor(-p_limit / resolution_kw) * resolution_kw if p_limit < 0 else p_limit
    return BackflowLimit(
        p_min_kw=float(p_min),
        n_minutes=int(p.size),
        n_violating_minutes=int(violating.sum()),
        p_transformer_min_kw=float(p.min()),
        quantile=float(quantile),
        n_violating_above=int(np.sum(p_bad > p_min)),
    )


def derive_backflow_limit(
    engine: PowerFlowEngine,
    p_base_kw: np.ndarray,
    q_base_kvar: np.ndarray,
    pv_kw_per_kwp: np.ndarray,
    pv_q_kvar_per_kwp: np.ndarray,
    kwp_per_bus: Sequence[np.ndarray],
    v_rise_limit_pu: float = 0.03,
    quantile: float = 0.0,
    say: Callable[[str], None] | None = None,
) -> BackflowLimit:
    """Run the year at each PV size and derive ``p_min_kw`` from the pooled minutes.

    Only daylight minutes (some PV somewhere) are simulated: without PV there is no backflow.

    Parameters
    ----------
    engine : power flow of the feeder.
    p_base_kw, q_base_kvar : load per bus without PV (passive + heaters on the no-DR schedule), shape (T, n)
        [kW], [kvar].
    pv_kw_per_kwp, pv_q_kvar_per_kwp : PV per kWp of each bus, shape (T, n) [kW/kWp], [kvar/kWp]
        (generator convention).
    kwp_per_bus : one PV size per simulated penetration, each shape (n,) [kWp].
    v_rise_limit_pu : voltage-rise limit [p.u.].
    quantile : share of the violating minutes allowed above the limit [-] (0: the safe limit).
    say : called with a short message before each year (progress).
    """
    p_tr, rise = [], []
    for res, _ in _daylight_years(
        engine, p_base_kw, q_base_kvar, pv_kw_per_kwp, pv_q_kvar_per_kwp, kwp_per_bus, say
    ):
        p_tr.append(res.p_slack_kw)
        rise.append(res.max_rise_pu)
    return backflow_limit_from_samples(
        np.concatenate(p_tr), np.concatenate(rise), v_rise_limit_pu, quantile=quantile
    )


def derive_backflow_limits(
    engine: PowerFlowEngine,
    p_base_kw: np.ndarray,
    q_base_kvar: np.ndarray,
    pv_kw_per_kwp: np.ndarray,
    pv_q_kvar_per_kwp: np.ndarray,
    kwp_per_bus: Sequence[np.ndarray],
    feeder_of_column: np.ndarray,
    v_rise_limit_pu: float = 0.03,
    quantile: float = 0.0,
    say: Callable[[str], None] | None = None,
) -> tuple[BackflowLimit, list[BackflowLimit]]:
    """The transformer's limit (:func:`derive_backflow_limit`) and the same derivation once per outgoing
    feeder, from one power flow of each year: each minute's power into the feeder paired with the highest
    rise on that feeder's buses.

    The power into a feeder is the sum of its buses' net loads (consumption minus PV, losses left out), the
    quantity the controller's feeder-head rows plan with, so a limit derived here is the one to register.

    Parameters
    ----------
    feeder_of_column : outgoing feeder (0, 1, ...) of each injection bus, column order of ``p_base_kw``,
        shape (n,) int.
    (the rest as :func:`derive_backflow_limit`)

    Returns
    -------
    (BackflowLimit, list[BackflowLimit])
        The transformer's limit, and one per feeder in feeder order (``p_transformer_min_kw`` is then the
        feeder head's most negative power).
    """
    of = np.asarray(feeder_of_column, dtype=np.int64)
    n_feeder = int(of.max()) + 1
    p_tr: list[np.ndarray] = []
    rise_tr: list[np.ndarray] = []
    p_head: list[list[np.ndarray]] = [[] for _ in range(n_feeder)]
    rise: list[list[np.ndarray]] = [[] for _ in range(n_feeder)]
    for res, p_net in _daylight_years(
        engine, p_base_kw, q_base_kvar, pv_kw_per_kwp, pv_q_kvar_per_kwp, kwp_per_bus, say, keep_v=True
    ):
        p_tr.append(res.p_slack_kw)
        rise_tr.append(res.max_rise_pu)
        v = np.asarray(res.v_pu, dtype=float)
        for f in range(n_feeder):
            cols = of == f
            p_head[f].append(p_net[:, cols].sum(axis=1))
            rise[f].append(v[:, cols].max(axis=1) - res.v_slack_pu)
    transformer = backflow_limit_from_samples(
        np.concatenate(p_tr), np.concatenate(rise_tr), v_rise_limit_pu, quantile=quantile
    )
    heads = [
        _head_limit(np.concatenate(p_head[f]), np.concatenate(rise[f]), v_rise_limit_pu, quantile)
        for f in range(n_feeder)
    ]
    return transformer, heads


def _head_limit(
    p_kw: np.ndarray, rise_pu: np.ndarray, v_rise_limit_pu: float, quantile: float
) -> BackflowLimit:
    """One feeder head's limit; a feeder none of whose minutes exceeded the rise limit gets the lowest power
    seen on it, rounded towards zero to 1 kW (every power above it was safe in the simulated years), and
    0 kW if it never exported (a limit above zero would ask the feeder to draw power, not limit backflow)."""
    if np.any(rise_pu > v_rise_limit_pu):
        return backflow_limit_from_samples(p_kw, rise_pu, v_rise_limit_pu, quantile=quantile)
    low = float(p_kw.min())
    return BackflowLimit(
        p_min_kw=float(-np.floor(-low)) if low < 0 else 0.0,
        n_minutes=int(p_kw.size),
        n_violating_minutes=0,
        p_transformer_min_kw=low,
        quantile=float(quantile),
    )


def _daylight_years(
    engine: PowerFlowEngine,
    p_base_kw: np.ndarray,
    q_base_kvar: np.ndarray,
    pv_kw_per_kwp: np.ndarray,
    pv_q_kvar_per_kwp: np.ndarray,
    kwp_per_bus: Sequence[np.ndarray],
    say: Callable[[str], None] | None,
    keep_v: bool = False,
) -> Iterator[tuple[PowerFlowResult, np.ndarray]]:
    """The power flow of the daylight minutes at each PV size, with the net load per bus (T', n) [kW]."""
    pv = np.asarray(pv_kw_per_kwp, dtype=float)
    daylight = np.any(pv > 0, axis=1)
    p_base = np.asarray(p_base_kw, dtype=float)[daylight]
    q_base = np.asarray(q_base_kvar, dtype=float)[daylight]
    pv = pv[daylight]
    pv_q = np.broadcast_to(np.asarray(pv_q_kvar_per_kwp, dtype=float), np.shape(pv_kw_per_kwp))[daylight]
    for kwp in kwp_per_bus:
        k = np.asarray(kwp, dtype=float)[None, :]
        if say is not None:
            say(f"power flow: year with {float(k.sum()):.1f} kWp")
        p_net = p_base - pv * k
        yield engine.run(p_net, q_base - pv_q * k, keep_v=keep_v), p_net
