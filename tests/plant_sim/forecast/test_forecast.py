"""Tests of the PV forecast error model (plant_sim.forecast.forecast)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sim.forecast import forecast as fc

N = 144  # steps per day at 10 min
MINUTES = np.arange(1440)


def pv_day(
    sunrise_min: int = 330, sunset_min: int = 1230, peak_kw: float = 8.65, cloud_seed: int = 0
) -> np.ndarray:
    """A synthetic measured PV day: a sine between sunrise and sunset with random cloud dips [kW]."""
    x = (MINUTES - sunrise_min) / (sunset_min - sunrise_min)
    clear = np.where((x > 0) & (x < 1), np.sin(np.pi * np.clip(x, 0, 1)), 0.0) * peak_kw
    rng = np.random.default_rng(cloud_seed)
    clouds = 1.0 - 0.6 * (rng.random(1440) < 0.15)
    p = clear * clouds
    p[(p > 0) & (p < 0.02)] = 0.0
    return p


P = pv_day()
DAY = np.flatnonzero(fc.smooth_pv(P) > 0)  # daylight steps of P
NOISELESS = fc.ForecastParams(noise_sd=0.0)


def factor(seed: int, issue_step: int, params: fc.ForecastParams, day_index: int = 0) -> np.ndarray:
    """Error factor (before noise) of one issue for every step of the day."""
    return fc.pv_error_factor(issue_step, fc.issue_draws(seed, day_index, issue_step, params), params)


# --- smoothing -------------------------------------------------------------------------------------------


def test_smoothing_keeps_energy_and_is_smoother_than_the_actual() -> None:
    smoothed = fc.smooth_pv(P, dataclasses.replace(NOISELESS, mask_night=False))
    assert smoothed.shape == (N,)
    assert np.isclose(smoothed.sum() / 6.0, P.sum() / 60.0, rtol=1e-9)  # night at both ends of the day
    means = fc.step_means(P)
    assert np.abs(np.diff(smoothed)).sum() < 0.5 * np.abs(np.diff(means)).sum()


def test_smoothing_of_a_constant_is_the_constant_inside_the_day() -> None:
    const = np.full(1440, 3.0)
    smoothed = fc.smooth_pv(const)
    assert np.allclose(smoothed[3:-3], 3.0)
    assert smoothed[0] < 3.0  # the moving average sees zeros outside the day


def test_negative_measurements_are_clipped() -> None:
    p = P.copy()
    p[P == 0] = -0.01  # inverter stand-by
    assert np.array_equal(fc.smooth_pv(p), fc.smooth_pv(P))


# --- reproducibility -------------------------------------------------------------------------------------


def test_reproducible_per_seed_and_different_across_seeds() -> None:
    a = fc.pv_forecast(P, 48, seed=7, day_index=3)
    b = fc.pv_forecast(P, 48, seed=7, day_index=3)
    assert np.array_equal(a, b)
    assert not np.allclose(a, fc.pv_forecast(P, 48, seed=8, day_index=3))
    assert not np.allclose(a, fc.pv_forecast(P, 48, seed=7, day_index=4))


def test_day_generator_equals_single_issues_and_day_ahead_is_issue_zero() -> None:
    day = fc.pv_forecasts_for_day(P, seed=11, day_index=2)
    assert list(day.issue_steps) == list(range(0, N, 6))
    for t, forecast in zip(day.issue_steps, day.p_kw, strict=True):
        assert forecast.shape == (N - t,)
        assert np.array_equal(forecast, fc.pv_forecast(P, int(t), seed=11, day_index=2))
    assert np.array_equal(day.day_ahead_p_kw, fc.pv_forecast(P, 0, seed=11, day_index=2))
    assert np.array_equal(day.issued_at(48), day.p_kw[8])
    with pytest.raises(KeyError):
        day.issued_at(7)


def test_forecast_of_a_day_does_not_depend_on_the_pv_curve_for_the_draws() -> None:
    # the error factor is a property of (seed, day, issue), so scaling the PV scales the forecast
    a = fc.pv_forecast(P, 30, seed=5, day_index=1)
    b = fc.pv_forecast(2.0 * P, 30, seed=5, day_index=1)
    assert np.allclose(b, 2.0 * a)


def test_several_columns_share_the_error_factor() -> None:
    both = np.stack([P, 0.5 * P], axis=1)
    f = fc.pv_forecast(both, 12, seed=3)
    assert f.shape == (N - 12, 2)
    assert np.allclose(f[:, 1], 0.5 * f[:, 0])
    assert np.allclose(f[:, 0], fc.pv_forecast(P, 12, seed=3), rtol=1e-12, atol=0)


# --- shape, sign, night ----------------------------------------------------------------------------------


def test_zero_at_night_and_never_negative() -> None:
    smoothed = fc.smooth_pv(P)
    night = smoothed == 0
    assert night[:20].all() and night[-20:].all()
    for t in (0, 30, 48, 100, 143):
        f = fc.pv_forecast(P, t, seed=1, params=dataclasses.replace(fc.ForecastParams(), noise_sd=0.5))
        assert np.all(f >= 0)
        assert np.all(f[night[t:]] == 0)


def test_night_mask_follows_the_actual_steps() -> None:
    smoothed = fc.smooth_pv(P)
    assert np.array_equal(smoothed > 0, fc.step_means(P) > 0)
    unmasked = fc.smooth_pv(P, dataclasses.replace(NOISELESS, mask_night=False))
    assert (unmasked > 0).sum() > (smoothed > 0).sum()  # the moving average spreads into the dawn


def test_factor_within_bounds_and_one_for_past_steps() -> None:
    params = fc.ForecastParams()
    for seed in range(40):
        for t in (0, 18, 48, 90):
            draws = fc.issue_draws(seed, 0, t, params)
            f = fc.pv_error_factor(t, draws, params)
            assert f.shape == (N,)
            assert np.all(f >= 1.0 - params.under_max) and np.all(f <= 1.0 + params.over_max)
            assert np.all(f[: t + 1] == 1.0)  # past steps and the issue step: zero error


def test_bounds_are_reached_only_in_the_tails() -> None:
    # at full look-ahead the bound on the side of the bias lies n_sigma standard deviations away:
    # over days reach 1.4 rarely (~0.13 %), and never exceed it
    params = dataclasses.replace(NOISELESS, bias_sign="over", bias_horizon_h=1.0)
    f = np.concatenate(
        [fc.pv_error_factor(0, fc.issue_draws(s, 0, 0, params), params)[6:] for s in range(200)]
    )
    assert np.isclose(np.mean(f), 1.2, atol=0.01)
    assert np.isclose(np.std(f), params.sigma_over, rtol=0.05)
    assert 0 < np.mean(f >= 1.4 - 1e-12) < 0.01
    assert np.isclose(params.sigma_over, 0.2 / 3) and np.isclose(params.sigma_under, 0.1 / 3)


def test_issue_step_forecast_is_the_smoothed_value_without_noise() -> None:
    smoothed = fc.smooth_pv(P)
    for t in (40, 60, 80):
        f = fc.pv_forecast(P, t, seed=2, params=NOISELESS)
        assert f[0] == smoothed[t]


def test_noise_is_applied_and_small() -> None:
    smoothed = fc.smooth_pv(P)
    noisy = fc.pv_forecast(P, 48, seed=4)
    clean = fc.pv_forecast(P, 48, seed=4, params=NOISELESS)
    day = smoothed[48:] > 0
    rel = noisy[day] / clean[day] - 1.0
    assert np.std(rel) > 0.005
    assert np.isclose(np.std(rel), fc.ForecastParams().noise_sd, rtol=0.5)


# --- bias and accuracy over the look-ahead ---------------------------------------------------------------


@pytest.mark.parametrize(("sign", "expected"), [("over", 1.0), ("under", -1.0)])
def test_mean_bias_grows_linearly_with_lookahead(sign: str, expected: float) -> None:
    params = dataclasses.replace(NOISELESS, bias_sign=sign)
    errors = np.array(
        [fc.pv_error_factor(0, fc.issue_draws(s, 0, 0, params), params) - 1 for s in range(300)]
    )
    mean = errors.mean(axis=0)
    h = np.array([12, 48, 96, 140])
    expected_mean = expected * params.bias_max * h / 144
    assert np.allclose(mean[h], expected_mean, atol=0.012)
    assert np.all(expected * np.diff(mean[h]) > 0)


def test_random_sign_gives_both_signs_shared_by_the_day() -> None:
    signs = {fc.issue_draws(s, 0, 0).bias_sign for s in range(30)}
    assert signs == {1.0, -1.0}
    for s in range(10):
        assert len({fc.issue_draws(s, 5, t).bias_sign for t in range(0, N, 6)}) == 1


def test_bias_sign_none_has_zero_mean() -> None:
    params = dataclasses.replace(NOISELESS, bias_sign="none")
    errors = np.array(
        [fc.pv_error_factor(0, fc.issue_draws(s, 0, 0, params), params) - 1 for s in range(300)]
    )
    assert np.allclose(errors.mean(axis=0)[100:], 0.0, atol=0.02)


def test_error_at_a_target_shrinks_as_the_issue_time_approaches() -> None:
    params = NOISELESS
    target = 90  # 15:00
    for seed in range(20):
        errs = [
            abs(fc.pv_error_factor(t, fc.issue_draws(seed, 0, t, params), params)[target] - 1)
            for t in range(0, target + 1, 6)
        ]
        assert np.all(np.diff(errs) <= 0)
        assert errs[-1] == 0.0


def test_error_shrinks_on_average_with_partial_issue_correlation() -> None:
    params = dataclasses.replace(NOISELESS, issue_correlation=0.5)
    smoothed = fc.smooth_pv(P)
    target = 78

    def mean_abs_error(t: int) -> float:
        errs = [fc.pv_forecast(P, t, s, 0, params)[target - t] / smoothed[target] - 1 for s in range(200)]
        return float(np.mean(np.abs(errs)))

    maes = [mean_abs_error(t) for t in (0, 24, 48, 72)]
    assert np.all(np.diff(maes) < 0)
    # and, unlike with issue_correlation = 1, the issues are not rescaled copies of each other
    a = fc.pv_error_factor(0, fc.issue_draws(1, 0, 0, params), params)[DAY] - 1
    b = fc.pv_error_factor(48, fc.issue_draws(1, 0, 48, params), params)[DAY] - 1
    ramp0, ramp48 = fc.lookahead_ramp(0, params)[DAY], fc.lookahead_ramp(48, params)[DAY]
    keep = ramp48 > 0
    assert not np.allclose(a[keep] / ramp0[keep], b[keep] / ramp48[keep])


def test_error_band_contains_the_noiseless_forecasts() -> None:
    params = NOISELESS
    for seed in range(30):
        draws = fc.issue_draws(seed, 0, 48, params)
        lo, hi = fc.pv_error_band(48, draws.bias_sign, params)
        f = fc.pv_error_factor(48, draws, params)
        # 3-sigma band: almost every step inside
        assert np.mean((f >= lo - 1e-12) & (f <= hi + 1e-12)) > 0.95
        assert np.all(lo[:49] == 1.0) and np.all(hi[:49] == 1.0)


def test_forecast_cap() -> None:
    params = dataclasses.replace(NOISELESS, bias_sign="over")
    uncapped = fc.pv_forecast(P, 0, seed=1, params=params)
    assert uncapped.max() > P.max()  # clear-day over-forecast exceeds the rated power
    capped = fc.pv_forecast(P, 0, seed=1, params=params, p_cap_kw=P.max())
    assert capped.max() <= P.max()
    assert np.array_equal(capped, np.minimum(uncapped, P.max()))
    day = fc.pv_forecasts_for_day(P, 1, 0, params, p_cap_kw=P.max())
    assert np.array_equal(day.day_ahead_p_kw, capped)
    with pytest.raises(ValueError):
        fc.pv_forecast(P, 0, seed=1, p_cap_kw=-1.0)


# --- the figure ------------------------------------------------------------------------------------------


def test_plot_forecast_at_hour_8(tmp_path) -> None:
    from plant_sim.plots.forecast import plot_forecast_at_hour

    out = tmp_path / "forecast_hour8.png"
    fig = plot_forecast_at_hour(P, seed=3, day_index=1, path=out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (ax,) = fig.axes
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert np.array_equal(lines["forecast issued 08:00"].get_ydata(), fc.pv_forecast(P, 48, 3, 1))
    assert np.array_equal(lines["day-ahead forecast (issued 00:00)"].get_ydata(), fc.pv_forecast(P, 0, 3, 1))
    assert np.array_equal(lines["actual (1 min)"].get_ydata(), P)
    with pytest.raises(ValueError):
        plot_forecast_at_hour(P, seed=3, hour=24)


# --- perfect and load forecasts --------------------------------------------------------------------------


def test_perfect_forecast_is_the_actual_mean() -> None:
    f = fc.pv_perfect_forecast(P, 30)
    assert f.shape == (N - 30,)
    assert np.allclose(f, P.reshape(N, 10).mean(axis=1)[30:])


def test_load_forecast_default_perfect_and_noisy_reproducible() -> None:
    load = 20.0 + 10.0 * np.sin(MINUTES / 1440 * 2 * np.pi) ** 2
    assert np.allclose(fc.load_forecast(load, 12, seed=1), load.reshape(N, 10).mean(axis=1)[12:])
    params = fc.ForecastParams(load_noise_sd=0.05)
    a = fc.load_forecast(load, 12, seed=1, params=params)
    assert np.array_equal(a, fc.load_forecast(load, 12, seed=1, params=params))
    assert not np.allclose(a, fc.load_forecast(load, 12, seed=2, params=params))
    rel = a / load.reshape(N, 10).mean(axis=1)[12:] - 1
    assert 0.02 < np.std(rel) < 0.08
    assert np.all(a >= 0)


# --- validation ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dt_min": 7},
        {"bias_max": 0.35},
        {"under_max": 1.0},
        {"bias_sign": "up"},
        {"noise_sd": -0.1},
        {"issue_correlation": 1.5},
        {"smoothing_window_min": 0},
    ],
)
def test_invalid_params_raise(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        fc.ForecastParams(**kwargs)


def test_invalid_inputs_raise() -> None:
    with pytest.raises(ValueError):
        fc.pv_forecast(P[:1000], 0, seed=1)
    with pytest.raises(ValueError):
        fc.pv_forecast(P, 144, seed=1)
    with pytest.raises(ValueError):
        fc.pv_forecast(P, 0, seed=-1)
    bad = P.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError):
        fc.pv_forecast(bad, 0, seed=1)


# --- property tests --------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    sunrise=st.integers(200, 500),
    length=st.integers(300, 900),
    peak=st.floats(0.1, 100.0),
    cloud_seed=st.integers(0, 2**16),
    seed=st.integers(0, 2**31),
    day_index=st.integers(0, 400),
    issue_step=st.integers(0, N - 1),
    noise_sd=st.floats(0.0, 0.5),
    sign=st.sampled_from(["random", "over", "under", "none"]),
)
def test_forecast_invariants(
    sunrise: int,
    length: int,
    peak: float,
    cloud_seed: int,
    seed: int,
    day_index: int,
    issue_step: int,
    noise_sd: float,
    sign: str,
) -> None:
    p = pv_day(sunrise, min(sunrise + length, 1430), peak, cloud_seed)
    params = fc.ForecastParams(noise_sd=noise_sd, bias_sign=sign)  # type: ignore[arg-type]
    f = fc.pv_forecast(p, issue_step, seed, day_index, params)
    smoothed = fc.smooth_pv(p, params)[issue_step:]
    assert f.shape == (N - issue_step,)
    assert np.all(np.isfinite(f)) and np.all(f >= 0)
    assert np.all(f[smoothed == 0] == 0)
    assert np.array_equal(f, fc.pv_forecast(p, issue_step, seed, day_index, params))
    draws = fc.issue_draws(seed, day_index, issue_step, params)
    factor = fc.pv_error_factor(issue_step, draws, params)
    assert np.all(factor >= 0.7) and np.all(factor <= 1.4)
    assert np.all(factor[: issue_step + 1] == 1.0)
    clean = fc.pv_forecast(p, issue_step, seed, day_index, dataclasses.replace(params, noise_sd=0.0))
    assert np.allclose(clean, smoothed * factor[issue_step:])
