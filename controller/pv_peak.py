"""The PV peak within a step: where eq. (1) and the grid rows are planned against it.

The forecast ``PvGroup.p_forecast_kw`` is the step's mean; the optional ``PvGroup.p_peak_kw`` is the
largest power within the step (e.g. the largest minute). The *spike* of a group at a step is
``peak - mean >= 0`` [kW]. The limits are planned with every PV group at its peak at once, while the
energy terms (PV revenue, shedding cost, the shedding bound ``P_shed <= P_PV``) keep the mean:

* eq. (1) backflow side: ``P_load + sum_i P_i B_i - sum_s (peak_s - P_shed_s) >= p_min``, i.e. the summed
  spike is subtracted from the transformer power;
* a grid row's PV term ``coef_pv (P_PV - P_shed)`` is taken at the peak, i.e. ``coef_pv @ spike`` is added
  to the row's constant.

A spike moves each limit's value in one direction (toward ``p_min_kw`` for the transformer; up or down
for a row, by the sign of ``coef_pv @ spike``). It is applied only at the steps where the limit it moves
toward can bind at the peak for *some* decision; elsewhere that limit cannot bind either way, and the mean
keeps the other side (``p_max_kw``, a row's opposite bound) exactly as without a peak. At the steps where a
spike is applied, the opposite side is evaluated at the peak too, which relaxes it by the spike; for the
transformer that side binds there only if the heaters switched on exceed ``p_max_kw - p_min_kw``.

Pure numpy; every route and the fallbacks use these shifts (through
:func:`controller.formulation.prepare` and :mod:`controller.fallback`), so they all plan and report the
same problem.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controller.grid_rows import RowArrays
from controller.problem import ControlProblem

#: Tolerance of the "can bind" screens [kW or row unit].
_BIND_TOL = 1e-9


def pv_spike_kw(problem: ControlProblem) -> np.ndarray | None:
    """Spike ``peak - mean`` of every PV group at every step, (S, N) [kW]; ``None`` when no group has a
    peak (groups without one have a spike of 0). ``problem`` must be valid."""
    if not any(v.p_peak_kw is not None for v in problem.pv_groups):
        return None
    n = problem.n_steps
    out = np.zeros((len(problem.pv_groups), n))
    for s, v in enumerate(problem.pv_groups):
        if v.p_peak_kw is not None:
            peak = np.asarray(v.p_peak_kw, dtype=float).reshape(n)
            out[s] = np.maximum(peak - np.asarray(v.p_forecast_kw, dtype=float).reshape(n), 0.0)
    return out


def transformer_spike_kw(
    p_load_kw: np.ndarray, pv_kw: np.ndarray, spike_kw: np.ndarray, p_min_kw: float
) -> np.ndarray:
    """The summed spike that eq. (1) subtracts from the transformer power at each step, (N,) [kW].

    It is the summed spike of the PV groups where ``p_min_kw`` can bind at the peak (all heaters off,
    nothing shed: ``P_load - sum_s peak_s < p_min_kw``), 0 elsewhere.

    Parameters
    ----------
    p_load_kw : (N,) passive load [kW]. pv_kw, spike_kw : (S, N) PV mean and spike per group [kW].
    p_min_kw : backflow limit [kW].
    """
    total = spike_kw.sum(axis=0)
    at_peak = np.asarray(p_load_kw, dtype=float) - pv_kw.sum(axis=0) - total
    return np.where(at_peak < p_min_kw - _BIND_TOL, total, 0.0)


def row_spike_shift(
    rows: RowArrays, p_ewh_kw: np.ndarray, pv_kw: np.ndarray, spike_kw: np.ndarray
) -> np.ndarray:
    """The shift that taking PV at its peak adds to each row's constant, (R, N) [row unit].

    ``coef_pv @ spike`` where the bound it moves toward (``upper`` for a positive shift, ``lower`` for a
    negative one) can be reached at the peak by some decision, 0 elsewhere.

    Parameters
    ----------
    rows : the stacked rows. p_ewh_kw : (G,) rated power per EWH group [kW].
    pv_kw, spike_kw : (S, N) PV mean and spike per group [kW].
    """
    shift = rows.coef_pv_per_kw @ spike_kw  # (R, N)
    ewh = rows.coef_ewh_per_kw * p_ewh_kw[None, :]  # (R, G): a group's effect when on
    pv_term = rows.coef_pv_per_kw[:, :, None] * pv_kw[None, :, :]  # (R, S, N): delivered mean, unshed
    # range of the row's value over all decisions (heaters on/off, PV shed 0 .. mean), at the peak
    v_max = rows.constant + np.maximum(ewh, 0.0).sum(axis=1)[:, None] + np.maximum(pv_term, 0.0).sum(axis=1)
    v_min = rows.constant + np.minimum(ewh, 0.0).sum(axis=1)[:, None] + np.minimum(pv_term, 0.0).sum(axis=1)
    up = (shift > 0.0) & (v_max + shift > rows.upper[:, None] + _BIND_TOL)
    down = (shift < 0.0) & (v_min + shift < rows.lower[:, None] - _BIND_TOL)
    return np.where(up | down, shift, 0.0)


def rows_at_peak(
    rows: RowArrays, p_ewh_kw: np.ndarray, pv_kw: np.ndarray, spike_kw: np.ndarray | None
) -> RowArrays:
    """``rows`` with their PV term at the peak (:func:`row_spike_shift` added to the constant); ``rows``
    itself without a spike or rows."""
    if spike_kw is None or rows.n_rows == 0:
        return rows
    shift = row_spike_shift(rows, p_ewh_kw, pv_kw, spike_kw)
    return dataclasses.replace(rows, constant=rows.constant + shift)


__all__ = ["pv_spike_kw", "row_spike_shift", "rows_at_peak", "transformer_spike_kw"]
