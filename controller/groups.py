"""Grouping of EWHs and PV units into controllable groups (paper III.B).

Members of one group are spread along the feeders, interleaved rather than neighbours: with the units
listed in feeder order (e.g. the bus indices of feeder A, then of feeder B), unit ``j`` of that order goes
to group ``j mod n_groups``. Switching a group then touches every section of the line a little rather than
one section a lot.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controller.errors import ProblemValidationError, ValidationIssue
from controller.problem import EwhGroup, PvControl, PvGroup


def interleaved_groups(order: Sequence[int], n_groups: int) -> tuple[tuple[int, ...], ...]:
    """Split units into ``n_groups`` interleaved groups.

    Parameters
    ----------
    order : unit indices in their order along the feeders (feeder A from the transformer out, then B).
    n_groups : number of groups, 1 .. len(order).

    Returns
    -------
    tuple of member tuples; group ``g`` holds ``order[g], order[g + n_groups], ...``.
    """
    units = [int(u) for u in order]
    if len(set(units)) != len(units):
        raise ProblemValidationError([ValidationIssue("order", "unit indices must be unique")])
    if not isinstance(n_groups, int | np.integer) or not 1 <= n_groups <= len(units):
        raise ProblemValidationError(
            [ValidationIssue("n_groups", f"must be an integer in [1, {len(units)}], got {n_groups!r}")]
        )
    return tuple(tuple(units[g :: int(n_groups)]) for g in range(int(n_groups)))


def make_ewh_groups(
    groups: Sequence[Sequence[int]],
    p_rated_kw: np.ndarray,
    soc_kwh: np.ndarray,
    soc_max_kwh: np.ndarray,
    draw_kwh: np.ndarray,
    soc_terminal_min_kwh: np.ndarray | None = None,
    on_before: np.ndarray | None = None,
) -> tuple[EwhGroup, ...]:
    """Aggregate EWH units into groups: summed power, SoC, capacity, draws and terminal minimum.

    Parameters
    ----------
    groups : member indices per group (indices into the unit arrays below).
    p_rated_kw, soc_kwh, soc_max_kwh : (U,) per unit [kW], [kWh], [kWh].
    draw_kwh : (U, N) draw per unit and step [kWh].
    soc_terminal_min_kwh : (U,) terminal minimum per unit [kWh] (default 0).
    on_before : (U,) bool, state of each unit before the first step; a group is on when its members are
        (members of one group always share their state; if they do not, the group counts as on when any is).
    """
    p = np.asarray(p_rated_kw, dtype=float)
    soc = np.asarray(soc_kwh, dtype=float)
    cap = np.asarray(soc_max_kwh, dtype=float)
    draw = np.asarray(draw_kwh, dtype=float)
    u = p.shape[0]
    term = np.zeros(u) if soc_terminal_min_kwh is None else np.asarray(soc_terminal_min_kwh, dtype=float)
    onb = np.zeros(u, dtype=bool) if on_before is None else np.asarray(on_before, dtype=bool)
    if draw.ndim != 2 or draw.shape[0] != u or any(a.shape != (u,) for a in (soc, cap, term, onb)):
        raise ProblemValidationError([ValidationIssue("units", f"all unit arrays must have {u} rows")])
    out = []
    for members in groups:
        idx = np.asarray(members, dtype=int)
        out.append(
            EwhGroup(
                p_rated_kw=float(p[idx].sum()),
                soc_kwh=float(soc[idx].sum()),
                soc_max_kwh=float(cap[idx].sum()),
                draw_kwh=draw[idx].sum(axis=0),
                soc_terminal_min_kwh=float(term[idx].sum()),
                on_before=bool(onb[idx].any()),
                members=tuple(int(i) for i in idx),
            )
        )
    return tuple(out)


def make_pv_groups(
    groups: Sequence[Sequence[int]],
    p_rated_kw: np.ndarray,
    p_forecast_kw: np.ndarray,
    control: PvControl | None = None,
    p_peak_kw: np.ndarray | None = None,
) -> tuple[PvGroup, ...]:
    """Aggregate PV units into groups: summed rating and forecast.

    Parameters
    ----------
    groups : member indices per group.
    p_rated_kw : (U,) rated power per unit [kWp].
    p_forecast_kw : (U, N) forecast available power per unit [kW].
    control : override; by default a single-member group ramps continuously and a larger group is
        switched off whole (paper III.B).
    p_peak_kw : optional (U, N) largest power within each step per unit [kW]; a group's peak is the sum of
        its members' (an upper bound of the peak of their sum).
    """
    p = np.asarray(p_rated_kw, dtype=float)
    f = np.asarray(p_forecast_kw, dtype=float)
    if f.ndim != 2 or f.shape[0] != p.shape[0]:
        raise ProblemValidationError([ValidationIssue("p_forecast_kw", f"must have shape ({p.shape[0]}, N)")])
    peak = None if p_peak_kw is None else np.asarray(p_peak_kw, dtype=float)
    if peak is not None and peak.shape != f.shape:
        raise ProblemValidationError(
            [ValidationIssue("p_peak_kw", f"must have shape {f.shape}, got {peak.shape}")]
        )
    out = []
    for members in groups:
        idx = np.asarray(members, dtype=int)
        ctl = control if control is not None else (PvControl.RAMP if idx.size == 1 else PvControl.ON_OFF)
        out.append(
            PvGroup(
                p_rated_kw=float(p[idx].sum()),
                p_forecast_kw=f[idx].sum(axis=0),
                control=ctl,
                members=tuple(int(i) for i in idx),
                p_peak_kw=None if peak is None else peak[idx].sum(axis=0),
            )
        )
    return tuple(out)
