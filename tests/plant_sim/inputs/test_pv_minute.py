"""Per-bus one-minute PV (plant_sim.inputs.pv_minute), rooftop positions (plant_sim.grid.feeder_geometry)."""

import json

import numpy as np
import pvlib
import pytest

from plant_sim.grid.feeder import Feeder, empty_buses, empty_lines
from plant_sim.grid.feeder_geometry import bus_positions_m, rooftop_positions_m
from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.inputs import pv_minute as pm
from plant_sim.inputs.disaggregation import cap_keeping_means, disaggregate, mean_preserving_base

PARAMS = pm.PvMinuteParams.default()
SITES = rooftop_positions_m(load_reference_feeder())
ALL_SITES = np.concatenate(SITES)


def _clear_sky15(n_days: int) -> np.ndarray:
    """A bell-shaped clear-sky day, 06:00-18:00, peak 0.85 kW/kWp, shape (n_days * 96,)."""
    t_h = (np.arange(96) + 0.5) / 4.0
    return np.tile(np.clip(np.sin(np.pi * (t_h - 6.0) / 12.0), 0.0, None) * 0.85, n_days)


def _variable_days(n_days: int = 6, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """15-min PV with a random clear-sky index per block (0.05 .. 1.15), clipped to 0.95 kW/kWp."""
    cs = _clear_sky15(n_days)
    kc = np.random.default_rng(seed).uniform(0.05, 1.15, cs.size)
    return np.minimum(cs * kc, 0.95), cs


def _run(model, pv15, cs15, seed=0, sites=SITES, v=None, params=PARAMS):
    n_days = pv15.size // 96
    v = np.full(n_days, 5.0) if v is None else v
    return pm.pv_minutes(model, pv15, cs15, sites, v, params, np.random.default_rng(seed))


# ----------------------------------------------------------------------------------------------
# invariants of every model
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", pm.PV_MINUTE_MODELS)
def test_every_model_keeps_15min_and_daily_energy_non_negative_below_the_limit(model):
    pv15, cs15 = _variable_days()
    x = _run(model, pv15, cs15)
    assert x.shape == (pv15.size * 15, len(SITES))
    block = x.reshape(-1, 15, x.shape[1]).mean(axis=1)
    np.testing.assert_allclose(block, np.repeat(pv15[:, None], x.shape[1], axis=1), rtol=1e-9, atol=1e-12)
    daily = x.reshape(-1, 1440, x.shape[1]).sum(axis=1) / 60.0
    target = pv15.reshape(-1, 96).sum(axis=1) / 4.0
    np.testing.assert_allclose(daily, np.repeat(target[:, None], x.shape[1], axis=1), rtol=1e-9)
    assert x.min() >= 0.0
    assert x.max() <= PARAMS.ac_limit_kw_per_kwp
    assert np.all(x[pv15.repeat(15) == 0.0] == 0.0)  # night stays dark


@pytest.mark.parametrize("model", ["wvm", "point_sensor"])
def test_random_models_are_seeded(model):
    pv15, cs15 = _variable_days(n_days=3)
    a, b, c = (_run(model, pv15, cs15, seed=s) for s in (7, 7, 8))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_interpolated_draws_nothing():
    pv15, cs15 = _variable_days(n_days=3)
    np.testing.assert_array_equal(_run("interpolated", pv15, cs15, 1), _run("interpolated", pv15, cs15, 2))
    ref = cap_keeping_means(mean_preserving_base(pv15), PARAMS.ac_limit_kw_per_kwp)
    np.testing.assert_allclose(_run("interpolated", pv15, cs15)[:, 0], ref, atol=1e-12)


@pytest.mark.parametrize("model", ["point_sensor", "interpolated"])
def test_lockstep_models_are_identical_at_every_bus(model):
    pv15, cs15 = _variable_days(n_days=3)
    x = _run(model, pv15, cs15)
    assert np.all(x == x[:, :1])


def test_point_sensor_is_the_disaggregation_with_the_fitted_table():
    pv15, cs15 = _variable_days(n_days=3)
    kc = pm.clear_sky_index(pv15, cs15, PARAMS.clear_sky_night_kw_per_kwp)
    ref = disaggregate(pv15, PARAMS.sigma_log(kc), PARAMS.window_min, np.random.default_rng(4))
    ref = cap_keeping_means(ref, PARAMS.ac_limit_kw_per_kwp)
    np.testing.assert_array_equal(_run("point_sensor", pv15, cs15, seed=4)[:, 5], ref)


# ----------------------------------------------------------------------------------------------
# the WVM
# ----------------------------------------------------------------------------------------------


def test_wvm_buses_differ_and_the_feeder_mean_is_smoother_than_a_bus():
    pv15, cs15 = _variable_days(n_days=10)
    x = _run("wvm", pv15, cs15)
    assert not np.allclose(x[:, 0], x[:, 19])
    day = pv15.repeat(15) > 0
    corr = np.corrcoef(np.diff(x[day], axis=0).T)
    assert 0.0 < corr[0, 1] < 0.99  # neighbours correlated, not identical
    assert corr[0, 1] > corr[0, 19]  # the far end of the other feeder less so
    s = pm.minute_stats(x, bus=0)
    assert s["feeder_smoother_than_bus"]
    assert s["feeder_ramp_p99_kw_per_kwp"] < 0.9 * s["bus_ramp_p99_kw_per_kwp"]
    assert s["feeder_excess_10min_median_day_kw_per_kwp"] < s["bus_excess_10min_median_day_kw_per_kwp"]
    assert s["feeder_excess_10min_max_kw_per_kwp"] < s["bus_excess_10min_max_kw_per_kwp"]


def test_wavelet_modes_are_pvlibs():
    x = np.random.default_rng(0).standard_normal((3000, 3)).cumsum(axis=0)
    modes, ts = pm.wavelet_modes(x)
    for k in range(3):
        _, ref, ts_ref = pvlib.scaling.wvm(x[:, k], np.array([[0.0, 0.0], [1.0, 0.0]]), 5.0, dt=60)
        np.testing.assert_allclose(modes[:, :, k], ref, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(ts, ts_ref)
    np.testing.assert_allclose(modes.sum(axis=0), x, atol=1e-12)


def test_bus_correlation_sums_to_pvlibs_variability_reduction():
    ts = pm.wvm_timescales_s()
    v = np.array([2.0, 7.5])
    b = pm.wvm_bus_correlation(SITES, v, ts)
    n = len(SITES)
    for d, speed in enumerate(v):
        vr = pvlib.scaling._compute_vr(ALL_SITES, speed, ts)  # the VR that pvlib.scaling.wvm applies
        feeder_var = b[d].sum(axis=(1, 2)) / n**2  # equal sites per bus: mean of all rooftops
        np.testing.assert_allclose(feeder_var[:-1], 1.0 / vr[:-1], rtol=1e-9)
        assert np.all(b[d, -1] == 1.0)  # approximation mode unsmoothed, as in pvlib
        lam = np.linalg.eigvalsh(b[d])
        assert lam.min() > -1e-10


def test_wvm_feeder_variance_per_timescale_matches_pvlib_wvm():
    """Feeder-mean fluctuation variance per WVM mode over that of a point sensor, against pvlib.

    Reference: ``pvlib.scaling.wvm`` applied to independent point-sensor fluctuations with all 200
    rooftop positions, its output's 15-minute block means removed (the model keeps the 15-minute
    means, so its fluctuations have none), decomposed again. Both sides are re-decomposed (the top-hat
    modes are not orthogonal, so this is not exactly 1 / VR_j). Tolerance: 8 % relative per mode; the
    estimates are from 60 days x 20 realisations, whose sampling error is about 2-4 % at 32-64 min.
    """
    n_days, n_real = 60, 20
    cs15 = _clear_sky15(n_days)
    pv15 = 0.5 * cs15
    v = np.full(n_days, 5.0)
    base = mean_preserving_base(pv15)
    x = _run("wvm", pv15, cs15, seed=1, v=v)
    points = np.stack(
        [_run("point_sensor", pv15, cs15, seed=100 + k, sites=SITES[:1], v=v)[:, 0] for k in range(n_real)], 1
    )
    f_point = points - base[:, None]

    def mode_var(f):
        return (pm.wavelet_modes(f)[0] ** 2).mean(axis=1)

    var_point = mode_var(f_point).mean(axis=1)
    ours = mode_var(x.mean(axis=1) - base) / var_point
    smoothed = np.stack(
        [pvlib.scaling.wvm(f_point[:, k], ALL_SITES, 5.0, dt=60)[0] for k in range(n_real)], 1
    )
    smoothed -= np.repeat(smoothed.reshape(-1, 15, n_real).mean(axis=1), 15, axis=0)
    pred = mode_var(smoothed).mean(axis=1) / var_point
    np.testing.assert_allclose(ours, pred, rtol=0.08)
    assert ours[0] < 0.6  # real smoothing at one minute on this feeder at 5 m/s


# ----------------------------------------------------------------------------------------------
# measured one-minute data
# ----------------------------------------------------------------------------------------------


def _measured(n_days=8, sigma=0.25, seed=9):
    cs15 = _clear_sky15(n_days)
    pv15 = 0.6 * cs15
    x = disaggregate(pv15, np.where(pv15 > 0, sigma, 0.0), PARAMS.window_min, np.random.default_rng(seed))
    return cap_keeping_means(x, 1.0), pv15


def test_measured_point_sensor_and_interpolated():
    x, _ = _measured()
    v = np.full(x.size // 1440, 5.0)
    ps = pm.pv_minutes_from_measured("point_sensor", x, SITES, v, PARAMS, np.random.default_rng(0))
    assert np.all(ps == x[:, None])
    it = pm.pv_minutes_from_measured("interpolated", x, SITES, v, PARAMS, np.random.default_rng(0))
    np.testing.assert_allclose(it[:, 3], mean_preserving_base(x.reshape(-1, 15).mean(axis=1)), atol=1e-12)


def test_measured_wvm_keeps_the_means_and_takes_the_spread_from_the_data():
    x, pv15 = _measured(sigma=0.25)
    v = np.full(x.size // 1440, 5.0)
    y = pm.pv_minutes_from_measured("wvm", x, SITES, v, PARAMS, np.random.default_rng(0))
    np.testing.assert_allclose(
        y.reshape(-1, 15, y.shape[1]).mean(axis=1), pv15[:, None] + 0 * y[::15], rtol=1e-9
    )
    assert y.min() >= 0.0 and y.max() <= PARAMS.ac_limit_kw_per_kwp
    assert not np.allclose(y[:, 0], y[:, 1])
    sig = pm.measured_block_sigma(x, PARAMS.window_min)
    day = pv15 > 0.1
    # recovers the spread that made the data (in variance: per block it is a noisy estimate)
    assert abs(np.sqrt(np.mean(sig[day] ** 2)) / 0.25 - 1.0) < 0.05
    quiet, _ = _measured(sigma=0.05)
    yq = pm.pv_minutes_from_measured("wvm", quiet, SITES, v, PARAMS, np.random.default_rng(0))
    assert np.std(np.diff(yq[:, 0])) < 0.5 * np.std(np.diff(y[:, 0]))  # quiet data, quiet output


# ----------------------------------------------------------------------------------------------
# fitted parameters and their fit
# ----------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_fit_recovers_known_noise_parameters():
    """Synthetic minutes made by the model with a known table and window: the fit must return them."""
    rng = np.random.default_rng(11)
    n_days = 60
    t_min = (np.arange(1440) + 0.5) / 60.0
    cs_min = np.tile(np.clip(np.sin(np.pi * (t_min - 5.0) / 14.0), 0.0, None) * 900.0, n_days)
    cs15 = cs_min.reshape(-1, 15).mean(axis=1)
    walk = np.cumsum(rng.normal(0.0, 0.1, cs15.size))  # a clear-sky index that wanders like weather
    kc = 1.2 - np.abs(np.mod(walk, 2.4) - 1.2)  # reflected into [0, 1.2]
    centres = tuple(np.arange(0.05, 1.2, 0.1))
    truth = pm.PvMinuteParams(centres, tuple(0.06 + 0.2 * np.sin(np.pi * np.array(centres) / 1.2)), 4)
    x = disaggregate(cs15 * kc, truth.sigma_log(kc), truth.window_min, rng)
    edges = np.round(np.arange(0.0, 1.21, 0.1), 10)
    fit = pm.fit_pv_noise(x, cs_min, rng, edges, 50.0, n_sim=8)
    assert fit.window_min == truth.window_min
    np.testing.assert_allclose(fit.model_sigma, fit.measured_sigma, rtol=0.02)
    want = truth.sigma_log(fit.kc_knots)
    np.testing.assert_allclose(fit.sigma_log_knots[1:], want[1:], rtol=0.1)
    # below kc 0.1 the base's own trend dominates the within-block spread: the knot is ill-conditioned
    np.testing.assert_allclose(fit.sigma_log_knots[0], want[0], rtol=0.3)


def test_embedded_params_reproduce_the_measured_bsrn_statistics():
    d = json.loads(pm.PARAMS_FILE.read_text())
    assert len(d["source"]["sha256_gz"]) == 64 and d["n_blocks"] > 1000
    np.testing.assert_allclose(
        d["model_on_measured_blocks"]["sigma_log_per_bin"], d["measured"]["sigma_log_per_bin"], rtol=0.03
    )
    np.testing.assert_allclose(
        d["model_on_measured_blocks"]["rho_lag_1_2_3"], d["measured"]["rho_lag_1_2_3"], atol=0.04
    )
    assert PARAMS.kc_knots == tuple(d["fit"]["kc_knots"])
    assert PARAMS.window_min == d["fit"]["window_min"]


def test_embedded_cloud_speed():
    days = np.datetime64("2015-01-01") + np.arange(365)
    v = pm.read_cloud_speed(days.astype("datetime64[m]"))
    assert v.shape == (365,) and np.all(v > 0.0) and 3.0 < np.median(v) < 15.0
    with pytest.raises(ValueError, match="2016-01-01"):
        pm.read_cloud_speed(np.array(["2015-12-31", "2016-01-01"], dtype="datetime64[D]"))
    with pytest.raises(FileNotFoundError, match="cloud speed"):
        pm.read_cloud_speed(days, path="/nonexistent/cloud.csv")


# ----------------------------------------------------------------------------------------------
# helpers and bad inputs
# ----------------------------------------------------------------------------------------------


def test_cap_columns_is_the_one_dimensional_cap_per_column():
    x = np.random.default_rng(2).gamma(2.0, 0.3, (15 * 40, 3))
    x = x / x.reshape(-1, 15, 3).mean(axis=1).repeat(15, axis=0) * 0.7
    y = pm.cap_columns_keeping_means(x, 1.0)
    for k in range(3):
        np.testing.assert_allclose(y[:, k], cap_keeping_means(x[:, k], 1.0), atol=1e-15)
    assert y.max() <= 1.0 and x.max() > 1.0


def test_minute_stats_on_a_known_series():
    x = np.zeros((2 * 1440, 2))
    x[600:660, :] = 0.5
    x[630, 0] = 1.0
    s = pm.minute_stats(x, bus=0)
    assert s["bus_ramp_max_kw_per_kwp"] == pytest.approx(0.5)
    assert s["bus_excess_10min_max_kw_per_kwp"] == pytest.approx(0.45)
    assert s["bus_days_at_ac_limit"] == 1 and s["feeder_days_at_ac_limit"] == 0
    assert s["feeder_ramp_max_kw_per_kwp"] == pytest.approx(0.25)  # the spike at one of two buses
    assert s["feeder_smoother_than_bus"] and s["feeder_to_bus_ramp_p99_ratio"] < 1.0
    with pytest.raises(ValueError, match="bus must be"):
        pm.minute_stats(x, bus=2)


def _call(**kw):
    pv15, cs15 = _variable_days(n_days=2)
    args = {
        "model": "wvm",
        "pv15_kw_per_kwp": pv15,
        "clear_sky15_kw_per_kwp": cs15,
        "site_positions_m": SITES,
        "cloud_speed_m_per_s": np.full(2, 5.0),
        "params": PARAMS,
        "rng": np.random.default_rng(0),
    }
    args.update(kw)
    return pm.pv_minutes(**args)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"model": "smooth"}, "wvm, point_sensor, interpolated"),
        ({"pv15_kw_per_kwp": np.zeros(100)}, "pv15_kw_per_kwp"),
        ({"pv15_kw_per_kwp": np.full(192, np.nan)}, "pv15_kw_per_kwp must be finite"),
        ({"pv15_kw_per_kwp": np.full(192, -0.1)}, "pv15_kw_per_kwp must be >= 0"),
        ({"pv15_kw_per_kwp": np.full(192, 1.2)}, "ac_limit_kw_per_kwp"),
        ({"clear_sky15_kw_per_kwp": np.zeros(96)}, "clear_sky15_kw_per_kwp"),
        ({"site_positions_m": [np.zeros((3, 3))]}, r"site_positions_m\[0\]"),
        ({"site_positions_m": np.zeros((20, 2))}, "site_positions_m"),
        ({"site_positions_m": []}, "site_positions_m"),
        ({"cloud_speed_m_per_s": np.full(3, 5.0)}, "cloud_speed_m_per_s must have shape"),
        ({"cloud_speed_m_per_s": np.array([5.0, 0.0])}, "cloud_speed_m_per_s must be finite and positive"),
    ],
)
def test_bad_inputs_name_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        _call(**kw)


def test_bad_params_and_rng():
    with pytest.raises(TypeError, match="params"):
        _call(params={"window_min": 5})
    with pytest.raises(TypeError, match="rng"):
        _call(rng=0)
    with pytest.raises(ValueError, match="kc_knots"):
        pm.PvMinuteParams(kc_knots=(0.5, 0.2), sigma_log_knots=(0.1, 0.1), window_min=5)
    with pytest.raises(ValueError, match="sigma_log_knots"):
        pm.PvMinuteParams(kc_knots=(0.2, 0.5), sigma_log_knots=(0.1, -0.1), window_min=5)
    with pytest.raises(ValueError, match="window_min"):
        pm.PvMinuteParams(kc_knots=(0.2,), sigma_log_knots=(0.1,), window_min=0)
    with pytest.raises(ValueError, match="pv_min_kw_per_kwp"):
        pm.pv_minutes_from_measured(
            "wvm", np.zeros(1000), SITES, np.ones(1), PARAMS, np.random.default_rng(0)
        )
    with pytest.raises(ValueError, match="model must be one of"):
        pm.pv_minutes_from_measured("x", np.zeros(1440), SITES, np.ones(1), PARAMS, np.random.default_rng(0))


# ----------------------------------------------------------------------------------------------
# rooftop positions
# ----------------------------------------------------------------------------------------------


def test_reference_feeder_positions_follow_the_line_lengths_and_are_distinct():
    feeder = load_reference_feeder()
    pos = bus_positions_m(feeder)
    for ln in feeder.line:
        d = np.linalg.norm(pos[int(ln["to_bus"])] - pos[int(ln["from_bus"])])
        assert d == pytest.approx(ln["length_km"] * 1000.0, rel=1e-12)
    path_km = feeder.path_length_km()
    for b, p_km in zip(feeder.load_bus_ids.tolist(), path_km, strict=True):
        assert np.linalg.norm(pos[b]) <= p_km * 1000.0 + 1e-9  # straight line at most the cable path
    sites = rooftop_positions_m(feeder)
    assert [len(s) for s in sites] == feeder.households.tolist()
    allp = np.concatenate(sites)
    assert len(np.unique(allp.round(6), axis=0)) == allp.shape[0]
    assert len({tuple(np.round(p, 6)) for p in pos.values()}) == len(pos)
    heads = [int(ln["to_bus"]) for ln in feeder.line if ln["from_bus"] == feeder.slack_bus]
    assert len(heads) == 2 and np.dot(pos[heads[0]], pos[heads[1]]) < 0  # opposite directions


def test_households_spread_along_the_feeding_line_and_an_empty_bus_gets_one_site():
    bus = empty_buses(4)
    bus["id"] = [0, 1, 2, 3]
    bus["u_rated_v"] = 400.0
    bus["households"] = [0, 4, 0, 2]
    line = empty_lines(3)
    line["id"] = [1, 2, 3]
    line["from_bus"] = [0, 1, 1]
    line["to_bus"] = [1, 2, 3]
    line["r_ohm"] = 0.01
    line["i_max_a"] = 100.0
    line["length_km"] = [0.1, 0.05, 0.02]
    feeder = Feeder("t", bus, line, slack_bus=0)
    sites = rooftop_positions_m(feeder)
    np.testing.assert_allclose(sites[0], [[12.5, 0.0], [37.5, 0.0], [62.5, 0.0], [87.5, 0.0]])
    np.testing.assert_allclose(sites[1], [[150.0, 0.0]])  # no households: the bus itself, straight on
    np.testing.assert_allclose(sites[2], [[100.0, 5.0], [100.0, 15.0]])  # second child turns left


def test_plot_writes_one_panel_per_model(tmp_path):
    from plant_sim.plots.pv_minute import plot_pv_minute_models

    pv15, cs15 = _variable_days(n_days=2)
    runs = {m: _run(m, pv15, cs15) for m in pm.PV_MINUTE_MODELS}
    fig = plot_pv_minute_models(runs, day_index=1, path=tmp_path / "m.png", pv15_kw_per_kwp=pv15)
    assert len(fig.axes) == 3 and (tmp_path / "m.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="day 2"):
        plot_pv_minute_models(runs, day_index=2)
