"""The ``chance`` and ``robust`` modes as a deterministic problem: the limits planned against a curve.

:func:`with_planning_curve` turns a problem whose :class:`~controller.uncertainty.Uncertainty` is ``chance``
or ``robust`` into the deterministic problem every route solves: each PV group's peak
(``PvGroup.p_peak_kw``, :mod:`controller.pv_peak`) becomes::

    peak[s, k] = min(max(curve[s, k], mean[s, k]) + spike[s, k],  max(p_rated_kw[s], mean[s, k]))

with ``curve`` the scenarios' ``level`` quantile (``chance``) or the upper bound (``robust``), ``mean`` the
point forecast and ``spike`` the group's own minute spike (peak - mean, 0 without a peak). So eq. (1)'s
backflow side and the grid rows hold for every PV outcome up to the curve, the energy terms (revenue,
shedding cost, the shedding bound) keep the point forecast, and a curve below the point forecast never
makes a plan less careful than the deterministic one.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controller.problem import ControlProblem, PvGroup
from controller.uncertainty import UncertaintyMode, planning_curve_kw


def with_planning_curve(problem: ControlProblem) -> ControlProblem:
    """The deterministic problem of a ``chance`` / ``robust`` problem (``problem`` must be valid); any
    other problem is returned as it is."""
    u = problem.uncertainty
    if u is None or u.mode not in (UncertaintyMode.CHANCE, UncertaintyMode.ROBUST):
        return problem
    curve = planning_curve_kw(u)
    n = problem.n_steps
    groups = []
    for s, v in enumerate(problem.pv_groups):
        mean = np.asarray(v.p_forecast_kw, dtype=float).reshape(n)
        groups.append(dataclasses.replace(v, p_peak_kw=peak_over_kw(v, mean, curve[s])))
    return dataclasses.replace(problem, pv_groups=tuple(groups), uncertainty=None)


def peak_over_kw(v: PvGroup, mean_kw: np.ndarray, curve_kw: np.ndarray) -> np.ndarray:
    """(N,) the peak of PV group ``v`` planned against ``curve_kw`` with ``mean_kw`` as its mean [kW]:
    ``max(curve, mean)`` plus the group's own minute spike (``p_peak_kw - p_forecast_kw``, 0 without a
    peak), within ``mean .. max(p_rated_kw, mean)``."""
    n = mean_kw.shape[0]
    spike = 0.0
    if v.p_peak_kw is not None:
        spike = np.asarray(v.p_peak_kw, dtype=float).reshape(n) - np.asarray(v.p_forecast_kw).reshape(n)
    cap = np.maximum(float(v.p_rated_kw), mean_kw)
    return np.maximum(np.minimum(np.maximum(curve_kw, mean_kw) + spike, cap), mean_kw)


__all__ = ["peak_over_kw", "with_planning_curve"]
