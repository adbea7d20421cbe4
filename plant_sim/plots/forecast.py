"""The paper's figure "PV forecast at hour 8": forecasts of one day against the actual (matplotlib, Agg).

Uses :class:`matplotlib.figure.Figure` directly (no ``pyplot`` state), so it renders with the Agg canvas
on any machine and never opens a window.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from plant_sim.forecast.forecast import (
    DEFAULT_FORECAST_PARAMS,
    MINUTES_PER_DAY,
    ForecastParams,
    issue_draws,
    pv_error_band,
    pv_forecast,
    smooth_pv,
)


def plot_forecast_at_hour(
    actual_p_kw_1min: np.ndarray,
    seed: int,
    day_index: int = 0,
    hour: int = 8,
    params: ForecastParams = DEFAULT_FORECAST_PARAMS,
    path: str | Path | None = None,
    title: str | None = None,
) -> Figure:
    """Plot the forecasts issued at 00:00 (day-ahead) and at ``hour`` against the actual PV of one day.

    Shows the 1-min actual, the smoothed curve the errors multiply, the day-ahead forecast, the forecast
    issued at ``hour`` with its error band (mean -+ ``n_sigma`` standard deviations, clipped to the bounds,
    before the noise term) and a marker at the issue time.

    Parameters
    ----------
    actual_p_kw_1min : measured PV power of the day, shape (1440,) [kW].
    seed : base seed of the run (>= 0), as used by the closed loop.
    day_index : index of the day in the run (>= 0).
    hour : issue hour of the second forecast, 0 .. 23. Default 8.
    params : forecast model parameters.
    path : if given, the figure is saved there as PNG.
    title : figure title; a default naming the issue hour is used when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (one axes).
    """
    actual = np.asarray(actual_p_kw_1min, dtype=float)
    if actual.shape != (MINUTES_PER_DAY,):
        raise ValueError(f"actual_p_kw_1min must have shape (1440,), got {actual.shape}")
    if not isinstance(hour, int) or not 0 <= hour < 24:
        raise ValueError(f"hour must be an integer in [0, 23], got {hour!r}")
    dt_h = params.dt_min / 60.0
    n = params.steps_per_day
    issue = hour * 60 // params.dt_min
    t_step_h = (np.arange(n) + 0.5) * dt_h  # step midpoints [h]
    smoothed = smooth_pv(actual, params)
    day_ahead = pv_forecast(actual, 0, seed, day_index, params)
    at_hour = pv_forecast(actual, issue, seed, day_index, params)
    lo, hi = pv_error_band(issue, issue_draws(seed, day_index, issue, params).bias_sign, params)

    fig = Figure(figsize=(8.0, 4.5), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(np.arange(MINUTES_PER_DAY) / 60.0, actual, color="0.6", lw=0.7, label="actual (1 min)")
    ax.plot(t_step_h, smoothed, color="k", lw=1.5, label="smoothed actual (10 min)")
    ax.plot(t_step_h, day_ahead, color="tab:blue", lw=1.2, ls="--", label="day-ahead forecast (issued 00:00)")
    ax.fill_between(
        t_step_h[issue:],
        (smoothed * lo)[issue:],
        (smoothed * hi)[issue:],
        color="tab:orange",
        alpha=0.2,
        lw=0,
        label=f"error band ({params.n_sigma:g} sigma, issued {hour:02d}:00)",
    )
    ax.plot(t_step_h[issue:], at_hour, color="tab:orange", lw=1.5, label=f"forecast issued {hour:02d}:00")
    ax.axvline(hour, color="tab:red", lw=0.8, ls=":")
    ax.set_xlim(0, 24)
    ax.set_xticks(range(0, 25, 3))
    ax.set_ylim(bottom=0)
    ax.set_xlabel("time of day [h]")
    ax.set_ylabel("PV power [kW]")
    ax.set_title(title if title is not None else f"PV forecast at hour {hour}")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize="small")
    if path is not None:
        fig.savefig(Path(path), format="png", dpi=120)
    return fig
