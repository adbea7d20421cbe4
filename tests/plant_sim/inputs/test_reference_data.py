"""The embedded reference year: shapes, time base, calibration (docs/calibration.md), gap rule, seeding."""

import numpy as np
import pytest

from plant_sim.inputs import reference_data as rd
from plant_sim.inputs.gaps import apply_gap_rule

N_HOUSEHOLDS = 200


@pytest.fixture(scope="module")
def ry():
    return rd.load_reference_year(0)


@pytest.fixture(scope="module")
def ry_seed1():
    return rd.load_reference_year(1)


def test_shapes_and_time_base(ry):
    d = ry.n_days
    assert ry.n_bus == 20 and ry.households_per_bus == 10
    assert ry.p_load_kw.shape == (d * 1440, 20) == ry.q_load_kvar.shape
    assert ry.pv_p_kw_per_kwp.shape == (d * 1440,) == ry.pv_q_kvar_per_kwp.shape
    assert ry.price_eur_per_mwh.shape == (d * 24,)
    assert ry.hot_water_profile.shape == (1440,)
    assert ry.day_start.dtype == np.dtype("datetime64[m]")
    assert ry.utc_offset_min == 60
    assert ry.data_start_rfc3339 == "2015-01-01T00:00:00+01:00"
    # kept days: strictly increasing midnights of 2015, dropped days absent
    assert np.all(np.diff(ry.day_start) >= np.timedelta64(1, "D"))
    assert np.all(ry.day_start.astype("datetime64[D]") == ry.day_start)
    assert d + ry.gap_report.n_dropped == 365
    assert not np.isin(ry.gap_report.dropped_dates, ry.dates).any()
    assert ry.minute_times.shape == (d * 1440,)
    assert ry.minute_times[1439] == ry.day_start[0] + np.timedelta64(1439, "m")
    for a in (ry.p_load_kw, ry.q_load_kvar, ry.pv_p_kw_per_kwp, ry.price_eur_per_mwh):
        assert np.all(np.isfinite(a))
        assert not a.flags.writeable


def test_missing_price_day_is_dropped_and_reported(ry):
    # SMARD 2015 has no Swiss prices for 2015-08-31 (CEST), i.e. 2015-08-30T23:00 .. 2015-08-31T22:00 standard
    dropped = [str(x) for x in ry.gap_report.dropped_dates]
    assert "2015-08-31" in dropped
    reasons = " ".join(r for d in ry.gap_report.dropped_days for r in d.reasons)
    assert "price_eur_per_mwh" in reasons


def test_pv_capacity_factor(ry):
    cf = ry.pv_p_kw_per_kwp.sum() / ry.pv_p_kw_per_kwp.size
    assert cf == pytest.approx(0.0983, abs=0.001)


def test_passive_consumption_per_household(ry):
    e_kwh_per_year = ry.p_load_kw.sum() / 60.0 / ry.n_days * 365.0 / N_HOUSEHOLDS
    assert e_kwh_per_year == pytest.approx(2231.0, abs=50.0)


def test_hot_water(ry):
    assert ry.hot_water_profile.min() >= 0.0
    e = ry.hot_water_profile.sum() * ry.hot_water_kwh_per_household_day
    assert e == pytest.approx(1.03, abs=0.01)
    assert ry.hot_water_draw_kwh_per_bus_minute.sum() == pytest.approx(10.3, abs=0.1)
    # a morning and an evening draw peak, little at night
    hourly = ry.hot_water_profile.reshape(24, 60).sum(axis=1)
    assert hourly[6:9].sum() > 3 * hourly[1:4].sum()


def test_yearly_peak_is_a_winter_evening_with_a_realistic_diversified_demand(ry):
    """Measured shapes (default): the 1-minute peak of 200 households is far below the paper's 220 kVA.

    See docs/data.md: the diversified peak of these households is about 0.6 kW each; the paper's 220 kVA
    is reachable only with the opt-in peak sharpening, tested below.
    """
    assert ry.params["load_peak_exponent"] == 1.0
    tot = ry.p_load_total_kw
    i = int(np.argmax(tot))
    month = ry.minute_times[i].astype("datetime64[M]").astype(int) % 12 + 1
    hour = (ry.minute_times[i] - ry.minute_times[i].astype("datetime64[D]")).astype(int) // 60
    assert month in (11, 12, 1, 2) and 16 <= hour <= 22
    admd_kw = tot[i] / N_HOUSEHOLDS
    assert 0.4 < admd_kw < 1.0
    assert tot[i] < 0.8 * 220.0
    assert ry.p_load_kw.max() < 25.0  # one bus of 10 households


@pytest.mark.slow
def test_opt_in_peak_sharpening_reaches_spec_peak():
    _, meta = rd._read_npz(rd.DATA_DIR / rd.REFERENCE_FILE)
    gamma = meta["build"]["load_peak_exponent_for_220_kw"]
    sharp = rd.load_reference_year(0, load_peak_exponent=gamma)
    assert sharp.p_load_total_kw.max() == pytest.approx(220.0, abs=5.0)
    e_kwh_per_year = sharp.p_load_kw.sum() / 60.0 / sharp.n_days * 365.0 / N_HOUSEHOLDS
    assert e_kwh_per_year == pytest.approx(2231.0, abs=50.0)


def test_reactive_power_at_the_power_factor(ry):
    cos_phi = ry.params["load_cos_phi"]
    s = np.hypot(ry.p_load_kw[:1440], ry.q_load_kvar[:1440])
    np.testing.assert_allclose(ry.p_load_kw[:1440] / s, cos_phi, rtol=1e-9)
    assert np.all(ry.q_load_kvar >= 0.0)


def test_pv_is_zero_at_night_and_bounded(ry):
    pv = ry.pv_p_kw_per_kwp.reshape(ry.n_days, 1440)
    assert np.all(pv[:, : 3 * 60] == 0.0)  # 00:00-03:00 local standard time
    assert np.all(pv[:, 22 * 60 :] == 0.0)
    assert pv.min() >= 0.0
    assert 0.6 < pv.max() <= ry.params["pv_ac_limit_kw_per_kwp"] + 1e-12
    # noon is sunnier than 8 am on average
    assert pv[:, 12 * 60 : 13 * 60].mean() > 2 * pv[:, 8 * 60 : 9 * 60].mean()


def test_weekends_sleep_in(ry):
    # calendar fix: in 2015 the late-morning/early-morning ratio is higher on Saturday and Sunday
    m = ry.p_load_total_kw.reshape(ry.n_days, 1440)
    weekday = (ry.dates.astype(np.int64) + 3) % 7  # Monday = 0
    ratio = m[:, 600:720].mean(axis=1) / m[:, 420:480].mean(axis=1)
    weekend = ratio[weekday >= 5].mean()
    workday = ratio[weekday < 5].mean()
    assert weekend > 1.2 * workday


def test_prices_are_swiss_2015(ry):
    p = ry.price_eur_per_mwh
    assert 25.0 < p.mean() < 60.0
    assert p.min() < p.mean() < p.max()
    # nights cheaper than the evening on average
    h = p.reshape(ry.n_days, 24).mean(axis=0)
    assert h[2:5].mean() < h[17:20].mean()


def test_15min_means_kept_by_the_disaggregation(ry):
    """Bus 15-min means equal the households' 15-min sums (up to the one calibration factor)."""
    arrays, meta = rd._read_npz(rd.DATA_DIR / rd.REFERENCE_FILE)
    hh = rd.households_15min_kw(
        rd._decode_load(arrays["load_profiles_w"]),
        arrays["household_profile"],
        arrays["household_shift_days"],
        ry.params["load_peak_exponent"],
    )
    day0 = np.datetime64(meta["first_day"], "m")
    days = day0 + np.arange(meta["n_days"]) * np.timedelta64(1, "D")
    _, keep, _ = apply_gap_rule({"p": (hh, 15), "price": (arrays["price_eur_per_mwh"], 60)}, days)
    hh_kept = hh[np.repeat(keep, 96)]
    bus = arrays["household_bus"]
    bus15 = np.stack([hh_kept[:, bus == b].sum(axis=1) for b in range(20)], axis=1)
    got15 = ry.p_load_kw.reshape(-1, 15, 20).mean(axis=1)
    ratio = got15 / bus15
    np.testing.assert_allclose(ratio, ratio.flat[0], rtol=1e-9)
    # minute variability is there
    assert np.abs(ry.p_load_kw - np.repeat(got15, 15, axis=0)).mean() > 0.01


def test_seeds(ry, ry_seed1):
    # same 15-min means and calendar, different minutes
    np.testing.assert_array_equal(ry.day_start, ry_seed1.day_start)
    a15 = ry.p_load_kw.reshape(-1, 15, 20).mean(axis=1)
    b15 = ry_seed1.p_load_kw.reshape(-1, 15, 20).mean(axis=1)
    np.testing.assert_allclose(a15, b15, rtol=1e-9)
    np.testing.assert_allclose(
        ry.pv_p_kw_per_kwp.reshape(-1, 15).mean(axis=1),
        ry_seed1.pv_p_kw_per_kwp.reshape(-1, 15).mean(axis=1),
        rtol=1e-9,
        atol=1e-12,
    )
    assert not np.allclose(ry.p_load_kw, ry_seed1.p_load_kw)
    assert not np.allclose(ry.pv_p_kw_per_kwp, ry_seed1.pv_p_kw_per_kwp)


@pytest.mark.slow
def test_reproducible_without_the_cache(ry):
    rd._load_cached.cache_clear()
    again = rd.load_reference_year(0)
    assert again is not ry
    np.testing.assert_array_equal(again.p_load_kw, ry.p_load_kw)
    np.testing.assert_array_equal(again.pv_p_kw_per_kwp, ry.pv_p_kw_per_kwp)
    assert rd.load_reference_year(0) is again  # cached per (seed, path)


def test_household_day_index_keeps_weekdays():
    idx = rd.household_day_index(365, np.array([0, 7, -7, 14]))
    assert np.all((idx - np.arange(365)[None, :]) % 7 == 0)
    assert idx.min() >= 0 and idx.max() < 365
    assert np.array_equal(idx[0], np.arange(365))
    assert idx[1, 0] == 7 and idx[1, -1] == 364 - 7


def test_households_on_buses_keeps_the_reference_and_repeats_with_a_week_shift():
    profile = np.arange(5, dtype=np.int16)
    shift = np.array([0, 7, 0, 14, 0], dtype=np.int16)
    bus = np.array([1, 0, 1, 0, 1], dtype=np.int16)
    same = rd.households_on_buses(profile, shift, bus, [2, 3])
    assert all(a is b for a, b in zip(same, (profile, shift, bus), strict=True))
    assert all(
        a is b
        for a, b in zip(rd.households_on_buses(profile, shift, bus, None), (profile, shift, bus), strict=True)
    )
    p, s, b = rd.households_on_buses(profile, shift, bus, [0, 4, 0, 3])
    assert p.tolist() == [0, 1, 2, 3, 4, 0, 1]
    assert s.tolist() == [0, 7, 0, 14, 0, 7, 14]  # the repeats one week further
    assert b.tolist() == [1, 1, 1, 1, 3, 3, 3]
    with pytest.raises(ValueError, match="non-negative"):
        rd.households_on_buses(profile, shift, bus, [-1, 2])


def test_the_year_mapped_onto_another_feeder(ry):
    """One column per injection bus; buses without households carry no load; every household keeps the
    reference's annual consumption; the reference's own counts give the reference year itself."""
    counts = [0, 3, 0, 25, 1, 0]
    y = rd.load_reference_year(
        households_per_bus=counts, site_positions_m=[np.zeros((max(c, 1), 2)) for c in counts]
    )
    assert y.p_load_kw.shape == (ry.n_minutes, len(counts))
    assert y.bus_households == tuple(counts)
    assert y.n_households == 29
    assert np.all(y.p_load_kw[:, [0, 2, 5]] == 0.0)
    assert np.all(y.p_load_kw[:, [1, 3, 4]].sum(axis=0) > 0.0)
    assert y.passive_kwh_per_household_year == pytest.approx(ry.passive_kwh_per_household_year, rel=1e-9)
    assert y.pv_p_kw_per_kwp.mean() == pytest.approx(ry.pv_p_kw_per_kwp.mean(), rel=1e-9)
    assert y.pv_bus_p_kw_per_kwp.shape == y.p_load_kw.shape
    # bus 3 (25 households) repeats the 200 embedded ones in part: its load is the sum of 25 profiles
    assert y.p_load_kw[:, 3].mean() == pytest.approx(25 / 3 * y.p_load_kw[:, 1].mean(), rel=0.35)
    same = rd.load_reference_year(households_per_bus=[10] * 20)
    assert same.bus_households is None and np.array_equal(same.p_load_kw, ry.p_load_kw)
