r"""PV (and passive-load) forecasts with the artificial error model of the paper (II.E).

The forecast of the 10-min mean PV power for target step ``k``, issued at step ``t <= k`` of the same day, is

.. math::

    \hat P_{k|t} = \tilde P_k \, f_{k|t} \, \max(0, 1 + \sigma_n n_{k|t}), \qquad
    f_{k|t} = \mathrm{clip}\bigl(1 + r_{k-t} (s b + \sigma_s z_{k|t}),\ 1 - u,\ 1 + o\bigr),

where

- :math:`\tilde P_k` is the smoothed measured curve: a centred moving average of ``smoothing_window_min``
  minutes over the 1-min actual (zero outside the day), then 10-min means, set to zero in the steps
  whose actual 10-min mean is zero (night);
- :math:`r_h = \min(h \Delta t / H, 1)` is the look-ahead ramp, ``h = k - t`` steps,
  ``H = bias_horizon_h``;
- :math:`s \in \{+1, -1\}` is the sign of the bias, drawn once per day (shared by the hourly issues) and
  :math:`b` = ``bias_max`` (20 %): the mean error grows linearly with the look-ahead up to 20 %;
- :math:`\sigma_s = (o - b)/n_\sigma` on over-forecast days and :math:`(u - b)/n_\sigma` on
  under-forecast days, so that the bound on the side of the bias (``over_max`` 40 %, ``under_max`` 30 %)
  lies ``n_sigma`` (3) standard deviations from the mean at full look-ahead; the clip enforces the bounds;
- :math:`z_{k|t} = \sqrt{\rho} z_k + \sqrt{1-\rho} w_{k|t}` with one standard normal :math:`z_k` per
  target step and day and ``rho = issue_correlation`` (default 1: re-issues differ only by the shrinking
  look-ahead, so the error at a given target step shrinks monotonically as the issue time approaches it);
- :math:`n_{k|t}` is the small independent noise term of every issue (``noise_sd``), applied after the
  clip and itself clipped so that the forecast never becomes negative.

Errors of past steps are zero (:func:`pv_error_factor` returns a factor of exactly 1 there) and past steps
are not part of a forecast. All random numbers come from :class:`numpy.random.Generator` objects seeded from
``(seed, day_index, stream, issue_step)`` with :class:`numpy.random.SeedSequence`, so any issue of any day is
reproducible on its own and the MPC, day-ahead and perfect runs of one seed share the same draws.
See ``docs/forecast.md`` for the decisions where the paper is vague.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from plant_sim.timebase import MINUTES_PER_DAY

#: Minutes in a (standard-time) day.

BiasSign = Literal["random", "over", "under", "none"]

_STREAM_DAY = 0
_STREAM_PV_ISSUE = 1
_STREAM_LOAD_ISSUE = 2


@dataclass(frozen=True)
class ForecastParams:
    """Parameters of the forecast error model (defaults: paper II.E and docs/forecast.md).

    Attributes
    ----------
    dt_min : forecast step [min]; must divide 1440. Default 10.
    smoothing_window_min : length of the centred moving average over the 1-min actual [min]. Default 60.
    mask_night : zero the smoothed curve in steps whose actual 10-min mean is zero. Default True.
    bias_max : mean relative error at full look-ahead [-]. Default 0.20.
    bias_horizon_h : look-ahead at which the mean error reaches ``bias_max`` [h]. Default 24.
    bias_sign : ``"random"`` (drawn once per day, over with probability ``p_over``), ``"over"``,
        ``"under"`` or ``"none"`` (zero mean). Default ``"random"``.
    p_over : probability of an over-forecast day when ``bias_sign == "random"`` [-]. Default 0.5.
    over_max : maximum over-estimation, upper bound of the factor is ``1 + over_max`` [-]. Default 0.40.
    under_max : maximum under-estimation, lower bound of the factor is ``1 - under_max`` [-]. Default 0.30.
    n_sigma : distance of the bound on the side of the bias from the mean at full look-ahead, in
        standard deviations [-]. Default 3.
    issue_correlation : correlation of the standard normal of one target step between two issues [-].
        Default 1.0.
    noise_sd : standard deviation of the multiplicative noise term added to every issue [-]. Default 0.02.
    load_noise_sd : standard deviation of the multiplicative noise of the passive-load forecast [-].
        Default 0.0 (perfect load forecast, as in the paper).
    """

    dt_min: int = 10
    smoothing_window_min: int = 60
    mask_night: bool = True
    bias_max: float = 0.20
    bias_horizon_h: float = 24.0
    bias_sign: BiasSign = "random"
    p_over: float = 0.5
    over_max: float = 0.40
    under_max: float = 0.30
    n_sigma: float = 3.0
    issue_correlation: float = 1.0
    noise_sd: float = 0.02
    load_noise_sd: float = 0.0

    def __post_init__(self) -> None:
        problems = []
        if not isinstance(self.dt_min, int | np.integer) or self.dt_min <= 0 or MINUTES_PER_DAY % self.dt_min:
            problems.append(f"dt_min must be a positive integer dividing 1440, got {self.dt_min!r}")
        if not isinstance(self.smoothing_window_min, int | np.integer) or self.smoothing_window_min < 1:
            problems.append(f"smoothing_window_min must be an integer >= 1, got {self.smoothing_window_min}")
        if self.bias_sign not in ("random", "over", "under", "none"):
            problems.append(f"bias_sign must be random, over, under or none, got {self.bias_sign!r}")
        for name in ("bias_max", "bias_horizon_h", "p_over", "over_max", "under_max", "n_sigma"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                problems.append(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("issue_correlation", "noise_sd", "load_noise_sd"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                problems.append(f"{name} must be a finite number >= 0, got {value!r}")
        if problems:
            raise ValueError("; ".join(problems))
        if self.bias_horizon_h <= 0 or self.n_sigma <= 0:
            problems.append("bias_horizon_h and n_sigma must be > 0")
        if self.p_over > 1 or self.issue_correlation > 1:
            problems.append("p_over and issue_correlation must be <= 1")
        if self.under_max >= 1:
            problems.append(f"under_max must be < 1 (the forecast stays positive), got {self.under_max}")
        if self.bias_max > min(self.over_max, self.under_max):
            problems.append(
                f"bias_max ({self.bias_max}) must not exceed over_max ({self.over_max}) "
                f"or under_max ({self.under_max})"
            )
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def steps_per_day(self) -> int:
        """Forecast steps per day [-] (144 at 10 min)."""
        return MINUTES_PER_DAY // int(self.dt_min)

    @property
    def sigma_over(self) -> float:
        """Standard deviation of the error at full look-ahead on an over-forecast day [-]."""
        return (self.over_max - self.bias_max) / self.n_sigma

    @property
    def sigma_under(self) -> float:
        """Standard deviation of the error at full look-ahead on an under-forecast day [-]."""
        return (self.under_max - self.bias_max) / self.n_sigma

    @property
    def sigma_none(self) -> float:
        """Standard deviation of the error at full look-ahead without bias (``bias_sign == "none"``) [-]."""
        return min(self.over_max, self.under_max) / self.n_sigma

    def sigma_for_sign(self, bias_sign: float) -> float:
        """Standard deviation at full look-ahead for a day with bias sign +1, -1 or 0 [-]."""
        if bias_sign > 0:
            return self.sigma_over
        if bias_sign < 0:
            return self.sigma_under
        return self.sigma_none


DEFAULT_FORECAST_PARAMS = ForecastParams()


@dataclass(frozen=True)
class IssueDraws:
    """The random numbers of one PV forecast issue.

    Attributes
    ----------
    bias_sign : sign of the day's bias, +1.0 (over), -1.0 (under) or 0.0 (no bias) [-].
    z : standard normal per target step of the day, already mixed across issues, shape (steps_per_day,) [-].
    noise : standard normal of the small noise term per target step, shape (steps_per_day,) [-].
    """

    bias_sign: float
    z: np.ndarray
    noise: np.ndarray


def _check_seed(seed: int, day_index: int) -> None:
    for name, value in (("seed", seed), ("day_index", day_index)):
        if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {value!r}")


def _check_issue_step(issue_step: int, params: ForecastParams) -> None:
    n = params.steps_per_day
    is_int = isinstance(issue_step, int | np.integer) and not isinstance(issue_step, bool)
    if not is_int or not 0 <= issue_step < n:
        raise ValueError(f"issue_step must be an integer in [0, {n - 1}], got {issue_step!r}")


def _rng(*entropy: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(e) for e in entropy]))


def bias_sign_of(u: float, params: ForecastParams) -> float:
    """The day's bias sign from a uniform draw ``u`` in [0, 1): +1 (over) with probability ``p_over`` when
    ``bias_sign`` is ``"random"``, else the fixed sign of ``bias_sign`` (+1, -1 or 0)."""
    if params.bias_sign == "random":
        return 1.0 if u < params.p_over else -1.0
    return {"over": 1.0, "under": -1.0, "none": 0.0}[params.bias_sign]


def issue_draws(
    seed: int, day_index: int, issue_step: int, params: ForecastParams = DEFAULT_FORECAST_PARAMS
) -> IssueDraws:
    """Random numbers of the PV forecast issued at ``issue_step`` of day ``day_index``.

    Parameters
    ----------
    seed : base seed of the run (>= 0).
    day_index : index of the day in the run (>= 0).
    issue_step : step of the day at which the forecast is issued, 0 .. steps_per_day-1.
    params : model parameters.

    Returns
    -------
    IssueDraws
        The day's bias sign and per-step normals are shared by every issue of the day; the issue's own
        normals (``w`` of the mixing and the noise) come from a stream of their own.
    """
    _check_seed(seed, day_index)
    _check_issue_step(issue_step, params)
    n = params.steps_per_day
    day_rng = _rng(seed, day_index, _STREAM_DAY)
    u_sign = day_rng.random()
    z_day = day_rng.standard_normal(n)
    issue_rng = _rng(seed, day_index, _STREAM_PV_ISSUE, issue_step)
    w = issue_rng.standard_normal(n)
    noise = issue_rng.standard_normal(n)
    sign = bias_sign_of(u_sign, params)
    rho = float(params.issue_correlation)
    z = z_day if rho == 1.0 else math.sqrt(rho) * z_day + math.sqrt(1.0 - rho) * w
    return IssueDraws(bias_sign=sign, z=z, noise=noise)


def _as_day(x: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim < 1 or arr.shape[0] != MINUTES_PER_DAY:
        raise ValueError(f"{name} must have 1440 minutes on its first axis, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _by_step(x_1min: np.ndarray, dt_min: int) -> np.ndarray:
    """One day's minutes as (1440 // dt_min, dt_min, ...) blocks of consecutive steps (validated)."""
    arr = _as_day(x_1min, "x_1min")
    return arr.reshape((MINUTES_PER_DAY // dt_min, dt_min, *arr.shape[1:]))


def step_means(x_1min: np.ndarray, dt_min: int = 10) -> np.ndarray:
    """Means over consecutive ``dt_min``-minute steps along the first axis.

    Parameters
    ----------
    x_1min : 1-min values of one day, shape (1440, ...) [any unit].
    dt_min : step length [min], divides 1440.

    Returns
    -------
    numpy.ndarray
        Step means, shape (1440 // dt_min, ...) [same unit].
    """
    return _by_step(x_1min, dt_min).mean(axis=1)


def step_maxima(x_1min: np.ndarray, dt_min: int = 10) -> np.ndarray:
    """Maxima over consecutive ``dt_min``-minute steps along the first axis.

    Parameters
    ----------
    x_1min : 1-min values of one day, shape (1440, ...) [any unit].
    dt_min : step length [min], divides 1440.

    Returns
    -------
    numpy.ndarray
        Step maxima, shape (1440 // dt_min, ...) [same unit].
    """
    return _by_step(x_1min, dt_min).max(axis=1)


def pv_perfect_peak(
    actual_p_kw_1min: np.ndarray, issue_step: int = 0, params: ForecastParams = DEFAULT_FORECAST_PARAMS
) -> np.ndarray:
    """Perfect PV peak: the actual largest minute of each 10-min step from ``issue_step`` to midnight.

    The companion of :func:`pv_perfect_forecast` (>= it at every step).

    Parameters
    ----------
    actual_p_kw_1min : measured PV power of one day, shape (1440,) or (1440, m) [kW].
    issue_step : first step, 0 .. steps_per_day-1.
    params : model parameters (``dt_min`` only).

    Returns
    -------
    numpy.ndarray
        Shape (steps_per_day - issue_step, ...) [kW], negative measurements set to zero.
    """
    _check_issue_step(issue_step, params)
    return np.maximum(step_maxima(actual_p_kw_1min, params.dt_min), 0.0)[issue_step:]


def smooth_pv(actual_p_kw_1min: np.ndarray, params: ForecastParams = DEFAULT_FORECAST_PARAMS) -> np.ndarray:
    """Smoothed measured PV curve that the forecast errors multiply.

    Negative measurements (inverter stand-by) are set to zero; a centred moving average of
    ``smoothing_window_min`` minutes (zero outside the day) is taken, then ``dt_min`` means; with
    ``mask_night`` the steps whose actual mean is zero are set to zero.

    Parameters
    ----------
    actual_p_kw_1min : measured PV power of one day, shape (1440,) or (1440, m) [kW].
    params : model parameters.

    Returns
    -------
    numpy.ndarray
        Smoothed 10-min mean PV power, shape (steps_per_day,) or (steps_per_day, m) [kW], >= 0.
    """
    p = np.maximum(_as_day(actual_p_kw_1min, "actual_p_kw_1min"), 0.0)
    w = int(params.smoothing_window_min)
    flat = p.reshape(MINUTES_PER_DAY, -1)
    padded = np.pad(flat, ((w // 2, w - 1 - w // 2), (0, 0)))
    csum = np.concatenate([np.zeros((1, flat.shape[1])), np.cumsum(padded, axis=0)], axis=0)
    moving = ((csum[w:] - csum[:-w]) / w).reshape(p.shape)
    smoothed = np.maximum(step_means(moving, params.dt_min), 0.0)
    if params.mask_night:
        smoothed = np.where(step_means(p, params.dt_min) > 0.0, smoothed, 0.0)
    return smoothed


def pv_perfect_forecast(
    actual_p_kw_1min: np.ndarray, issue_step: int = 0, params: ForecastParams = DEFAULT_FORECAST_PARAMS
) -> np.ndarray:
    """Perfect forecast: the actual 10-min mean PV power from ``issue_step`` to midnight.

    Parameters
    ----------
    actual_p_kw_1min : measured PV power of one day, shape (1440,) or (1440, m) [kW].
    issue_step : first step of the forecast, 0 .. steps_per_day-1.
    params : model parameters (``dt_min`` only).

    Returns
    -------
    numpy.ndarray
        Shape (steps_per_day - issue_step, ...) [kW], negative measurements set to zero.
    """
    _check_issue_step(issue_step, params)
    return np.maximum(step_means(actual_p_kw_1min, params.dt_min), 0.0)[issue_step:]


def lookahead_ramp(issue_step: int, params: ForecastParams = DEFAULT_FORECAST_PARAMS) -> np.ndarray:
    """Look-ahead ramp ``r_h = min(h dt / H, 1)`` per target step of the day, 0 for past steps.

    Parameters
    ----------
    issue_step : step at which the forecast is issued.
    params : model parameters.

    Returns
    -------
    numpy.ndarray
        Shape (steps_per_day,) [-].
    """
    _check_issue_step(issue_step, params)
    h = np.arange(params.steps_per_day) - issue_step
    return np.clip(h * params.dt_min / (60.0 * params.bias_horizon_h), 0.0, 1.0)


def pv_error_factor(
    issue_step: int, draws: IssueDraws, params: ForecastParams = DEFAULT_FORECAST_PARAMS
) -> np.ndarray:
    """Error factor ``f_{k|t}`` of one issue for every step of the day, before the noise term.

    Parameters
    ----------
    issue_step : step at which the forecast is issued.
    draws : the issue's random numbers (:func:`issue_draws`).
    params : model parameters.

    Returns
    -------
    numpy.ndarray
        Shape (steps_per_day,) [-]; exactly 1 for past steps and the issue step (zero error),
        within ``[1 - under_max, 1 + over_max]`` everywhere.
    """
    ramp = lookahead_ramp(issue_step, params)
    sigma = params.sigma_for_sign(draws.bias_sign)
    factor = 1.0 + ramp * (draws.bias_sign * params.bias_max + sigma * draws.z)
    return np.clip(factor, 1.0 - params.under_max, 1.0 + params.over_max)


def pv_error_band(
    issue_step: int, bias_sign: float, params: ForecastParams = DEFAULT_FORECAST_PARAMS
) -> tuple[np.ndarray, np.ndarray]:
    """Band of the error factor (mean -+ ``n_sigma`` standard deviations, clipped to the bounds).

    Parameters
    ----------
    issue_step : step at which the forecast is issued.
    bias_sign : +1, -1 or 0, the day's bias sign (``IssueDraws.bias_sign``).
    params : model parameters.

    Returns
    -------
    (lower, upper)
        Factors per step of the day, each shape (steps_per_day,) [-].
    """
    ramp = lookahead_ramp(issue_step, params)
    mean = 1.0 + ramp * bias_sign * params.bias_max
    half = ramp * params.n_sigma * params.sigma_for_sign(bias_sign)
    lo, hi = 1.0 - params.under_max, 1.0 + params.over_max
    return np.clip(mean - half, lo, hi), np.clip(mean + half, lo, hi)


def _noise_factor(noise: np.ndarray, sd: float) -> np.ndarray:
    return np.maximum(1.0 + sd * noise, 0.0)


def _broadcast(factor: np.ndarray, like: np.ndarray) -> np.ndarray:
    return factor.reshape(factor.shape + (1,) * (like.ndim - 1))


def pv_forecast(
    actual_p_kw_1min: np.ndarray,
    issue_step: int,
    seed: int,
    day_index: int = 0,
    params: ForecastParams = DEFAULT_FORECAST_PARAMS,
    p_cap_kw: float | np.ndarray | None = None,
) -> np.ndarray:
    """PV forecast issued at ``issue_step``: 10-min mean power from the issue step to midnight.

    Parameters
    ----------
    actual_p_kw_1min : measured PV power of the day, shape (1440,) or (1440, m) [kW]; with several
        columns (e.g. PV groups under the same sky) every column gets the same error factor.
    issue_step : step at which the forecast is issued (the current step), 0 .. steps_per_day-1.
    seed : base seed of the run (>= 0).
    day_index : index of the day in the run (>= 0).
    params : model parameters.
    p_cap_kw : optional upper limit of the forecast, scalar or shape (m,) [kW], e.g. the installed
        rated power (a multiplicative over-forecast of a clear day can exceed it). Default: no limit.

    Returns
    -------
    numpy.ndarray
        Shape (steps_per_day - issue_step,) or (steps_per_day - issue_step, m) [kW]; >= 0, zero where the
        smoothed actual is zero. Identical for identical arguments.
    """
    smoothed = smooth_pv(actual_p_kw_1min, params)
    return _pv_forecast_from_smoothed(smoothed, issue_step, seed, day_index, params, p_cap_kw)


def _pv_forecast_from_smoothed(
    smoothed: np.ndarray,
    issue_step: int,
    seed: int,
    day_index: int,
    params: ForecastParams,
    p_cap_kw: float | np.ndarray | None,
) -> np.ndarray:
    draws = issue_draws(seed, day_index, issue_step, params)
    factor = pv_error_factor(issue_step, draws, params) * _noise_factor(draws.noise, params.noise_sd)
    forecast = (smoothed * _broadcast(factor, smoothed))[issue_step:]
    if p_cap_kw is not None:
        cap = np.asarray(p_cap_kw, dtype=float)
        if np.any(~np.isfinite(cap)) or np.any(cap < 0):
            raise ValueError("p_cap_kw must be finite and >= 0")
        forecast = np.minimum(forecast, cap)
    return forecast


def hourly_issue_steps(params: ForecastParams = DEFAULT_FORECAST_PARAMS) -> np.ndarray:
    """Steps of the hourly issues of one day (0, 6, 12, ... at 10 min), shape (24,) [-]."""
    per_hour = 60 // int(params.dt_min) if 60 % int(params.dt_min) == 0 else None
    if per_hour is None:
        raise ValueError(f"hourly issues need dt_min dividing 60, got {params.dt_min}")
    return np.arange(0, params.steps_per_day, per_hour)


@dataclass(frozen=True)
class DayPvForecasts:
    """All PV forecasts of one day.

    Attributes
    ----------
    issue_steps : steps at which the forecasts were issued, shape (n_issues,) [-].
    p_kw : one forecast per issue, the one issued at ``issue_steps[i]`` has shape
        (steps_per_day - issue_steps[i], ...) [kW].
    smoothed_p_kw : the smoothed actual, shape (steps_per_day, ...) [kW].
    bias_sign : the day's bias sign, +1, -1 or 0 [-].
    """

    issue_steps: np.ndarray
    p_kw: tuple[np.ndarray, ...]
    smoothed_p_kw: np.ndarray
    bias_sign: float

    def issued_at(self, issue_step: int) -> np.ndarray:
        """The forecast issued at ``issue_step`` [kW]; ``KeyError`` if there was no such issue."""
        hits = np.flatnonzero(self.issue_steps == issue_step)
        if hits.size == 0:
            raise KeyError(f"no forecast issued at step {issue_step}")
        return self.p_kw[int(hits[0])]

    @property
    def day_ahead_p_kw(self) -> np.ndarray:
        """The forecast issued at 00:00 for the whole day [kW]."""
        return self.issued_at(0)


def pv_forecasts_for_day(
    actual_p_kw_1min: np.ndarray,
    seed: int,
    day_index: int,
    params: ForecastParams = DEFAULT_FORECAST_PARAMS,
    issue_steps: np.ndarray | None = None,
    p_cap_kw: float | np.ndarray | None = None,
) -> DayPvForecasts:
    """The day-ahead forecast (issued at 00:00) and the hourly re-issues of one day.

    Parameters
    ----------
    actual_p_kw_1min : measured PV power of the day, shape (1440,) or (1440, m) [kW].
    seed : base seed of the run (>= 0).
    day_index : index of the day in the run (>= 0).
    params : model parameters.
    issue_steps : steps to issue at; default every full hour (:func:`hourly_issue_steps`).
    p_cap_kw : optional upper limit of the forecasts [kW] (see :func:`pv_forecast`).

    Returns
    -------
    DayPvForecasts
        Every forecast equals ``pv_forecast(actual_p_kw_1min, step, seed, day_index, params, p_cap_kw)``.
    """
    steps = hourly_issue_steps(params) if issue_steps is None else np.asarray(issue_steps, dtype=int)
    smoothed = smooth_pv(actual_p_kw_1min, params)
    forecasts = tuple(
        _pv_forecast_from_smoothed(smoothed, int(t), seed, day_index, params, p_cap_kw) for t in steps
    )
    sign = issue_draws(seed, day_index, int(steps[0]) if steps.size else 0, params).bias_sign
    return DayPvForecasts(issue_steps=steps, p_kw=forecasts, smoothed_p_kw=smoothed, bias_sign=sign)


def load_forecast(
    actual_p_kw_1min: np.ndarray,
    issue_step: int,
    seed: int,
    day_index: int = 0,
    params: ForecastParams = DEFAULT_FORECAST_PARAMS,
) -> np.ndarray:
    """Passive-load forecast: the actual 10-min means times ``1 + load_noise_sd * N(0, 1)``.

    With the default ``load_noise_sd = 0`` this is the perfect load forecast of the paper, which studies
    PV errors only. The noise is independent per issue, step and column, and clipped at zero.

    Parameters
    ----------
    actual_p_kw_1min : measured passive load of the day, shape (1440,) or (1440, m) [kW].
    issue_step : step at which the forecast is issued, 0 .. steps_per_day-1.
    seed : base seed of the run (>= 0).
    day_index : index of the day in the run (>= 0).
    params : model parameters.

    Returns
    -------
    numpy.ndarray
        Shape (steps_per_day - issue_step, ...) [kW].
    """
    _check_seed(seed, day_index)
    _check_issue_step(issue_step, params)
    means = step_means(actual_p_kw_1min, params.dt_min)[issue_step:]
    if params.load_noise_sd == 0.0:
        return means
    noise = _rng(seed, day_index, _STREAM_LOAD_ISSUE, issue_step).standard_normal(means.shape)
    return means * _noise_factor(noise, params.load_noise_sd)
