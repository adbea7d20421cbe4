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

from controller.problem import ControlProblem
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
        spike = 0.0 if v.p_peak_kw is None else np.asarray(v.p_peak_kw, dtype=float).reshape(n) - mean
        cap = np.maximum(float(v.p_rated_kw), mean)
        peak = np.minimum(np.maximum(curve[s], mean) + spike, cap)
        groups.append(dataclasses.replace(v, p_peak_kw=np.maximum(peak, mean)))
    return dataclasses.replace(problem, pv_groups=tuple(groups), uncertainty=None)


__all__ = ["with_planning_curve"]
