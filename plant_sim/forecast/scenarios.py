"""What a forecaster knows of its own errors: PV scenarios and an upper bound around a forecast.

The uncertainty-aware controller modes (``controller.uncertainty``) receive, beside the point forecast
``F[k|t]`` of :func:`plant_sim.forecast.forecast.pv_forecast`, ``K`` scenarios of the PV that may come
and the worst over-production the error model allows. Both are built from the forecast and the error
model of docs/forecast.md alone, never from the realised PV:

* scenario ``j``: ``F[k|t] / f_j[k|t]`` with ``f_j`` a fresh draw of the error factor of the same issue
  and look-ahead (its own bias sign, per-step normals and noise), so the scenarios' errors are correlated
  in time as the model makes them (the day's bias is common to every step of a scenario), and grow with
  the look-ahead; capped at the installed power;
* upper bound: ``F[k|t] / ((1 - r_h u) (1 - n_sigma noise_sd))``: the lowest error factor the model allows
  at look-ahead ``h`` (the under-forecast bound ``u`` = ``under_max`` reached at full look-ahead, the
  noise at ``n_sigma`` standard deviations), capped at the installed power.

Scenarios are seeded from ``(seed, day_index, 3, issue_step, j)``, a stream of their own, so adding them
changes no other draw of a run, and any issue's scenarios are reproducible on their own.
"""

from __future__ import annotations

import numpy as np

from plant_sim.forecast.forecast import (
    DEFAULT_FORECAST_PARAMS,
    ForecastParams,
    IssueDraws,
    bias_sign_of,
    lookahead_ramp,
    pv_error_factor,
)

_STREAM_SCENARIO = 3
#: Default number of PV scenarios sent to the controller [-].
N_SCENARIOS_DEFAULT = 8
#: Smallest error factor a scenario divides by [-] (the noise term can in principle reach 0).
_FACTOR_FLOOR = 1e-3


def _factor_draws(seed: int, day_index: int, issue_step: int, j: int, params: ForecastParams) -> IssueDraws:
    rng = np.random.default_rng(np.random.SeedSequence([seed, day_index, _STREAM_SCENARIO, issue_step, j]))
    u_sign = rng.random()
    z = rng.standard_normal(params.steps_per_day)
    noise = rng.standard_normal(params.steps_per_day)
    return IssueDraws(bias_sign=bias_sign_of(u_sign, params), z=z, noise=noise)


def _capped(x: np.ndarray, p_cap_kw: float | np.ndarray | None) -> np.ndarray:
    if p_cap_kw is None:
        return x
    cap = np.asarray(p_cap_kw, dtype=float)
    if np.any(~np.isfinite(cap)) or np.any(cap < 0):
        raise ValueError("p_cap_kw must be finite and >= 0")
    return np.minimum(x, np.maximum(cap, 0.0))


def pv_scenarios(
    forecast_kw: np.ndarray,
    issue_step: int,
    seed: int,
    day_index: int,
    n_scenarios: int = N_SCENARIOS_DEFAULT,
    params: ForecastParams = DEFAULT_FORECAST_PARAMS,
    p_cap_kw: float | np.ndarray | None = None,
) -> np.ndarray:
    """``n_scenarios`` scenarios of the available PV around a forecast issued at ``issue_step``.

    Parameters
    ----------
    forecast_kw : the point forecast from the issue step to midnight, shape (N,) or (N, m) [kW]; every
        column (e.g. PV groups under one sky) gets the same factor in a scenario.
    issue_step : step of the issue, 0 .. steps_per_day-1; N = steps_per_day - issue_step.
    seed, day_index : the run's seed and the day (>= 0).
    n_scenarios : K >= 1.
    params : the error model.
    p_cap_kw : optional cap, scalar or (m,) [kW] (the installed power).

    Returns
    -------
    numpy.ndarray
        Shape (K, N) or (K, N, m) [kW], >= 0; identical for identical arguments.
    """
    fc = np.asarray(forecast_kw, dtype=float)
    n = params.steps_per_day - int(issue_step)
    if fc.shape[0] != n:
        raise ValueError(f"forecast_kw has {fc.shape[0]} steps, the issue at step {issue_step} needs {n}")
    if isinstance(n_scenarios, bool) or not isinstance(n_scenarios, int) or n_scenarios < 1:
        raise ValueError(f"n_scenarios must be an integer >= 1, got {n_scenarios!r}")
    out = np.empty((n_scenarios, *fc.shape))
    for j in range(n_scenarios):
        d = _factor_draws(int(seed), int(day_index), int(issue_step), j, params)
        f = pv_error_factor(issue_step, d, params) * np.maximum(1.0 + params.noise_sd * d.noise, 0.0)
        f = np.maximum(f[issue_step:], _FACTOR_FLOOR)
        out[j] = fc / f.reshape(f.shape + (1,) * (fc.ndim - 1))
    return _capped(out, p_cap_kw)


def pv_upper_bound(
    forecast_kw: np.ndarray,
    issue_step: int,
    params: ForecastParams = DEFAULT_FORECAST_PARAMS,
    p_cap_kw: float | np.ndarray | None = None,
) -> np.ndarray:
    """The most PV the error model allows behind a forecast issued at ``issue_step``, the shape of
    ``forecast_kw`` ((N,) or (N, m)) [kW] (see the module docstring)."""
    fc = np.asarray(forecast_kw, dtype=float)
    ramp = lookahead_ramp(issue_step, params)[issue_step:]
    low = (1.0 - ramp * params.under_max) * max(1.0 - params.n_sigma * params.noise_sd, _FACTOR_FLOOR)
    low = np.maximum(low, _FACTOR_FLOOR)
    return _capped(fc / low.reshape(low.shape + (1,) * (fc.ndim - 1)), p_cap_kw)


__all__ = ["N_SCENARIOS_DEFAULT", "pv_scenarios", "pv_upper_bound"]
