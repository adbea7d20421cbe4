"""The daily hot-water demand a DSO can learn, instead of being told it (pure numpy).

A DSO meters each heater's daily energy (AMI) and reads its tank's state; the hot water delivered on a day
is the heating energy minus the tank's gain. :func:`learned_daily_kwh` forecasts a day's demand as the mean
delivered energy of the last :data:`WINDOW_DAYS` days (a moving-average, seasonal-naive forecast: the
season moves the demand by well under 1 % a week), or the registered mean where there is no history yet.
The plant keeps the true draws; only what the controller is told changes.
"""

from __future__ import annotations

import numpy as np

#: Days of metered history the forecast averages [-].
WINDOW_DAYS = 7

#: What the closed loop tells the controller of the day's draws: ``oracle`` (the true draws) or ``learned``
#: (:func:`learned_daily_kwh` times the daily profile).
DRAW_FORECASTS = ("oracle", "learned")


def delivered_kwh(heat_kwh: np.ndarray, soc_start_kwh: np.ndarray, soc_end_kwh: np.ndarray) -> np.ndarray:
    """Hot water delivered over a period, per heater [kWh]: metered heating energy minus the tank's gain.

    Parameters
    ----------
    heat_kwh : (n,) heating energy metered over the period [kWh].
    soc_start_kwh, soc_end_kwh : (n,) tank state at its start and end [kWh].
    """
    return np.asarray(heat_kwh, dtype=float) - (
        np.asarray(soc_end_kwh, dtype=float) - np.asarray(soc_start_kwh, dtype=float)
    )


def learned_daily_kwh(
    history_kwh: np.ndarray, mean_kwh: np.ndarray, window_days: int = WINDOW_DAYS
) -> np.ndarray:
    """Forecast of a day's hot-water demand per heater [kWh].

    Parameters
    ----------
    history_kwh : (k, n) delivered energy of the past ``k`` days, oldest first (k may be 0) [kWh].
    mean_kwh : (n,) the registered mean demand, used without history [kWh].
    window_days : days averaged [-].

    Returns
    -------
    numpy.ndarray
        (n,) the mean of the last ``window_days`` days (of all, when fewer), never below 0 [kWh].
    """
    if window_days < 1:
        raise ValueError(f"window_days must be >= 1, got {window_days}")
    hist = np.asarray(history_kwh, dtype=float)
    mean = np.asarray(mean_kwh, dtype=float)
    if hist.size == 0:
        return mean.copy()
    if hist.ndim != 2 or hist.shape[1] != mean.shape[0]:
        raise ValueError(f"history_kwh must have shape (k, {mean.shape[0]}), got {hist.shape}")
    return np.maximum(hist[-window_days:].mean(axis=0), 0.0)
