"""15-min -> 1-min disaggregation: block means kept, non-negative, seeded, statistics as fitted."""

import numpy as np
import pytest

from plant_sim.inputs.disaggregation import (
    block_stats,
    cap_keeping_means,
    disaggregate,
    disaggregate_group_sums,
    fit_minute_variability,
    mean_preserving_base,
    pv_sigma_log,
    smoothed_normal,
)


def _means(n_blocks=2000, k=3, seed=5):
    rng = np.random.default_rng(seed)
    m = rng.gamma(2.0, 0.3, (n_blocks, k))
    m[100:140] = 0.0  # zero blocks (PV at night)
    return m


def test_base_keeps_means_and_is_continuous_for_a_ramp():
    m = np.arange(1.0, 11.0)
    b = mean_preserving_base(m)
    np.testing.assert_allclose(b.reshape(-1, 15).mean(axis=1), m, rtol=1e-12)
    inner = b[15:-15]
    assert np.max(np.abs(np.diff(inner))) < 0.1  # ramp of 1 per 15 min: no jumps at block edges


def test_disaggregate_keeps_every_block_mean_and_is_non_negative():
    m = _means()
    x = disaggregate(m, 0.3, 5, np.random.default_rng(1))
    assert x.shape == (m.shape[0] * 15, m.shape[1])
    np.testing.assert_allclose(x.reshape(-1, 15, m.shape[1]).mean(axis=1), m, rtol=1e-12, atol=1e-15)
    assert x.min() >= 0.0
    assert np.all(x[100 * 15 : 140 * 15] == 0.0)
    assert np.std(x - np.repeat(m, 15, axis=0)) > 0.01  # it does add variability


def test_disaggregate_is_seeded():
    m = _means()
    a = disaggregate(m, 0.3, 5, np.random.default_rng(7))
    b = disaggregate(m, 0.3, 5, np.random.default_rng(7))
    c = disaggregate(m, 0.3, 5, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_array_sigma_one_dimensional():
    m = _means(k=1)[:, 0]
    sig = np.where(np.arange(m.size) % 2 == 0, 0.0, 0.5)
    x = disaggregate(m, sig, 3, np.random.default_rng(0)).reshape(-1, 15)
    np.testing.assert_allclose(x.mean(axis=1), m, rtol=1e-12, atol=1e-15)
    # blocks with sigma 0 carry only the smooth base: much less spread than the noisy ones
    spread = x.std(axis=1) / np.maximum(m, 1e-9)
    assert np.median(spread[1::2]) > 3 * np.median(spread[::2])


def test_smoothed_normal_autocorrelation_is_triangular():
    z = smoothed_normal(np.random.default_rng(0), 200_000, 1, 4)[:, 0]
    assert abs(z.std() - 1.0) < 0.02
    for lag, rho in [(1, 0.75), (2, 0.5), (4, 0.0)]:
        assert abs(np.corrcoef(z[lag:], z[:-lag])[0, 1] - rho) < 0.02


def test_fit_recovers_the_parameters_of_synthetic_data():
    rng = np.random.default_rng(3)
    m = rng.gamma(3.0, 0.3, 6000)
    x = disaggregate(m, 0.25, 4, rng)
    sigma, window, meas_sigma, meas_rho = fit_minute_variability(x, np.random.default_rng(4))
    assert window == 4
    assert sigma == pytest.approx(0.25, rel=0.05)
    s2, rho2 = block_stats(x)
    assert meas_sigma == pytest.approx(s2)
    np.testing.assert_allclose(meas_rho, rho2)


def test_group_sums_keep_group_means_and_match_member_variance():
    rng = np.random.default_rng(2)
    m = rng.gamma(2.0, 0.3, (3000, 40))
    group = np.arange(40) % 4
    x = disaggregate_group_sums(m, group, 0.3, 5, np.random.default_rng(9))
    sums = np.stack([m[:, group == g].sum(axis=1) for g in range(4)], axis=1)
    np.testing.assert_allclose(x.reshape(-1, 15, 4).mean(axis=1), sums, rtol=1e-12)
    # same within-block variance as summing independently disaggregated members
    ref = disaggregate(m, 0.3, 5, np.random.default_rng(10))
    ref_sum = np.stack([ref[:, group == g].sum(axis=1) for g in range(4)], axis=1)
    v_group = np.var(x - mean_preserving_base(sums))
    v_ref = np.var(ref_sum - mean_preserving_base(sums))
    assert v_group == pytest.approx(v_ref, rel=0.1)


def test_pv_sigma_is_zero_when_clear_or_dark_and_largest_at_half():
    kc = np.array([np.nan, 0.0, 0.25, 0.5, 0.75, 1.0, 1.3])
    s = pv_sigma_log(kc, 0.4)
    np.testing.assert_allclose(s, [0.0, 0.0, 0.3, 0.4, 0.3, 0.0, 0.0])


def test_cap_keeps_block_means_and_the_limit():
    rng = np.random.default_rng(4)
    m = rng.uniform(0.0, 0.95, 500)
    x = disaggregate(m, 0.4, 5, rng)
    assert x.max() > 1.0
    y = cap_keeping_means(x, 1.0)
    assert y.max() <= 1.0 + 1e-12
    np.testing.assert_allclose(y.reshape(-1, 15).mean(axis=1), m, rtol=1e-12)
    untouched = x.reshape(-1, 15).max(axis=1) <= 1.0
    np.testing.assert_array_equal(y.reshape(-1, 15)[untouched], x.reshape(-1, 15)[untouched])
