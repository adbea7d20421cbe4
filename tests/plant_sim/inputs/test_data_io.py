"""Bring-your-own data: format, validation (all issues at once), gap rule, round trip."""

import numpy as np
import pandas as pd
import pytest

from plant_sim.errors import DataValidationError
from plant_sim.inputs.data_io import read_user_year as _read_user_year
from plant_sim.inputs.data_io import write_user_files
from plant_sim.inputs.reference_data import load_user_year

DAY0 = np.datetime64("2015-06-01T00:00", "m")
N_DAYS = 2


def _ts(start: np.datetime64, n: int, step_min: int, offset: str = "+01:00") -> list[str]:
    t = start + np.arange(n) * np.timedelta64(step_min, "m")
    return [f"{x.astype('datetime64[s]')}{offset}" for x in t]


def _frames(n_days: int = N_DAYS):
    n = n_days * 1440
    minute = np.arange(n) % 1440
    load = pd.DataFrame(
        {
            "timestamp": _ts(DAY0, n, 1),
            "bus_1_p_kw": 2.0 + np.sin(minute / 1440 * 2 * np.pi),
            "bus_2_p_kw": 3.0 + 0.001 * np.arange(n),
        }
    )
    pv_p = np.clip(np.sin((minute - 360) / 720 * np.pi), 0.0, None) * 0.8
    pv = pd.DataFrame({"timestamp": _ts(DAY0, n, 1), "pv_p_kw_per_kwp": pv_p})
    price = pd.DataFrame(
        {"timestamp": _ts(DAY0, n_days * 24, 60), "price_eur_per_mwh": 30.0 + np.arange(n_days * 24)}
    )
    return load, pv, price


def _write(tmp_path, load, pv, price, suffix="csv"):
    paths = []
    for name, df in (("load", load), ("pv", pv), ("price", price)):
        p = tmp_path / f"{name}.{suffix}"
        if suffix == "csv":
            df.to_csv(p, index=False)
        else:
            df.to_parquet(p, index=False)
        paths.append(p)
    return paths


def read_user_year(*args, **kwargs):
    """The reader with the measured minutes at every bus (the format tests compare them as written)."""
    kwargs.setdefault("pv_minute_model", "point_sensor")
    return _read_user_year(*args, **kwargs)


def _issues(exc_info) -> list[tuple[str, str, str]]:
    return [(i.file, i.column, i.problem) for i in exc_info.value.issues]


def test_happy_path(tmp_path):
    load, pv, price = _frames()
    ry = load_user_year(
        *_write(tmp_path, load, pv, price), households_per_bus=10, pv_minute_model="point_sensor"
    )
    assert ry.n_days == 2 and ry.n_bus == 2
    assert ry.day_start[0] == DAY0
    np.testing.assert_allclose(ry.p_load_kw[:, 1], load["bus_2_p_kw"])
    np.testing.assert_allclose(ry.pv_p_kw_per_kwp, pv["pv_p_kw_per_kwp"])
    np.testing.assert_allclose(ry.price_eur_per_mwh, price["price_eur_per_mwh"])
    np.testing.assert_allclose(ry.q_load_kvar, ry.p_load_kw * np.tan(np.arccos(0.97)))
    assert np.all(ry.pv_q_kvar_per_kwp == 0.0)
    assert ry.gap_report.n_dropped == 0
    assert ry.hot_water_profile.sum() == pytest.approx(1.0)


def test_offsets_are_converted_to_local_standard_time(tmp_path):
    load, pv, price = _frames()
    # the same instants written in UTC and in CEST
    load["timestamp"] = _ts(DAY0 - np.timedelta64(60, "m"), len(load), 1, "Z")
    price["timestamp"] = _ts(DAY0 + np.timedelta64(60, "m"), len(price), 60, "+02:00")
    ry = read_user_year(*_write(tmp_path, load, pv, price))
    assert ry.day_start[0] == DAY0 and ry.n_days == 2
    np.testing.assert_allclose(ry.price_eur_per_mwh, price["price_eur_per_mwh"])


def test_missing_columns(tmp_path):
    load, pv, price = _frames()
    with pytest.raises(DataValidationError) as ei:
        read_user_year(
            *_write(
                tmp_path,
                load.drop(columns=["bus_1_p_kw", "bus_2_p_kw"]),
                pv.rename(columns={"pv_p_kw_per_kwp": "pv_kw"}),
                price.drop(columns=["timestamp"]),
            )
        )
    got = _issues(ei)
    cols = {(f.split("/")[-1], c) for f, c, p in got if "missing column" in p}
    assert ("load.csv", "bus_<n>_p_kw") in cols
    assert ("pv.csv", "pv_p_kw_per_kwp") in cols
    assert ("price.csv", "timestamp") in cols


def test_non_monotonic_and_duplicated_time(tmp_path):
    load, pv, price = _frames()
    ts = list(load["timestamp"])
    ts[10], ts[11] = ts[11], ts[10]
    load["timestamp"] = ts
    ts = list(pv["timestamp"])
    ts[20] = ts[19]
    pv["timestamp"] = ts
    with pytest.raises(DataValidationError) as ei:
        read_user_year(*_write(tmp_path, load, pv, price))
    got = _issues(ei)
    assert any(f.endswith("load.csv") and "non-monotonic" in p for f, _, p in got)
    assert any(f.endswith("pv.csv") and "duplicated time" in p for f, _, p in got)


def test_wrong_resolution(tmp_path):
    load, pv, price = _frames()
    load = load.iloc[::7].reset_index(drop=True)  # 7-minute data
    price = pd.DataFrame({"timestamp": _ts(DAY0, 96, 30), "price_eur_per_mwh": np.ones(96)})
    with pytest.raises(DataValidationError) as ei:
        read_user_year(*_write(tmp_path, load, pv, price))
    got = _issues(ei)
    assert any(f.endswith("load.csv") and "wrong resolution" in p and "7 min" in p for f, _, p in got)
    assert any(f.endswith("price.csv") and "wrong resolution" in p for f, _, p in got)


def _coarse(frame: pd.DataFrame, step_min: int) -> pd.DataFrame:
    """Interval means of a minute frame at ``step_min`` minutes, stamped at each interval's start."""
    values = frame.drop(columns="timestamp").to_numpy()
    means = values.reshape(-1, step_min, values.shape[1]).mean(axis=1)
    out = pd.DataFrame(means, columns=[c for c in frame.columns if c != "timestamp"])
    out.insert(0, "timestamp", list(frame["timestamp"].iloc[::step_min]))
    return out


@pytest.mark.parametrize(
    ("step_min", "model"),
    [(5, "wvm"), (15, "wvm"), (15, "point_sensor"), (30, "point_sensor"), (60, "interpolated")],
)
def test_coarse_load_and_pv_become_minutes_keeping_every_interval_mean(tmp_path, step_min, model):
    load, pv, price = _frames()
    load15, pv15 = _coarse(load, step_min), _coarse(pv, step_min)
    ry = _read_user_year(
        *_write(tmp_path, load15, pv15, price),
        households_per_bus=[3, 40],
        pv_minute_model=model,
        site_positions_m=[np.array([[0.0, 0.0]]), np.array([[200.0, 0.0]])],
    )
    assert ry.n_minutes == N_DAYS * 1440 and ry.bus_households == (3, 40)
    got = ry.p_load_kw.reshape(-1, step_min, 2).mean(axis=1)
    np.testing.assert_allclose(got, load15[["bus_1_p_kw", "bus_2_p_kw"]].to_numpy(), rtol=1e-9)
    assert np.all(ry.p_load_kw >= 0.0)
    # the minute noise of 3 households is larger than that of 40 (relative to the bus mean)
    rel = ry.p_load_kw / np.repeat(got, step_min, axis=0) - 1.0
    assert rel[:, 0].std() > rel[:, 1].std() > 0.0
    pv_bus = ry.pv_bus_p_kw_per_kwp
    np.testing.assert_allclose(
        pv_bus.reshape(-1, step_min, 2).mean(axis=1),
        np.repeat(pv15[["pv_p_kw_per_kwp"]].to_numpy(), 2, axis=1),
        rtol=1e-9,
        atol=1e-12,
    )
    assert pv_bus.min() >= 0.0 and pv_bus.max() <= 1.0
    assert ry.params["load_resolution_min"] == step_min and ry.params["pv_resolution_min"] == step_min
    if model != "interpolated":  # minute variability where the interval is not clear
        assert (
            np.abs(np.diff(pv_bus[:, 0])).max()
            > np.abs(np.diff(np.repeat(pv15["pv_p_kw_per_kwp"], step_min))).max() / step_min
        )


def test_columns_without_their_unit_are_refused_with_the_expected_name(tmp_path):
    load, pv, price = _frames()
    load = load.rename(columns={"bus_2_p_kw": "bus_2_p_w"})
    pv = pv.rename(columns={"pv_p_kw_per_kwp": "pv_p"})
    with pytest.raises(DataValidationError) as ei:
        read_user_year(*_write(tmp_path, load, pv, price))
    got = _issues(ei)
    assert any(f.endswith("load.csv") and c == "bus_2_p_w" and "bus_<n>_p_kw" in p for f, c, p in got)
    assert any(f.endswith("pv.csv") and c == "pv_p" and "pv_p_kw_per_kwp" in p for f, c, p in got)


def test_a_study_that_needs_a_year_refuses_shorter_files(tmp_path):
    load, pv, price = _frames()
    with pytest.raises(DataValidationError) as ei:
        read_user_year(*_write(tmp_path, load, pv, price), min_days=365)
    got = _issues(ei)
    assert {f.rsplit("/", 1)[-1] for f, _, _ in got} == {"load.csv", "pv.csv", "price.csv"}
    assert all("covers 2.0 days (2015-06-01 to 2015-06-02)" in p and "365" in p for _, _, p in got)


def test_files_that_share_too_few_days_are_refused(tmp_path):
    from plant_sim.inputs.data_io import check_coverage

    spans = [("load.csv", 366.0, "2015-01-01", "2015-12-31"), ("pv.csv", 366.0, "2015-07-01", "2016-06-30")]
    with pytest.raises(DataValidationError, match=r"184 days in common \(2015-07-01 to 2015-12-31\)"):
        check_coverage(spans, 365)
    check_coverage(spans[:1], 365)  # one file spanning the year passes


def test_a_bus_column_count_that_is_not_the_feeders_is_named(tmp_path):
    """Equal households on every bus: the count is checked against the feeder's buses (its rooftops)."""
    load, pv, price = _frames()
    sites = [np.zeros((1, 2)) for _ in range(3)]
    with pytest.raises(DataValidationError) as ei:
        _read_user_year(*_write(tmp_path, load, pv, price), households_per_bus=1, site_positions_m=sites)
    got = _issues(ei)
    assert any(f.endswith("load.csv") and "2 bus columns" in p and "3 load buses" in p for f, _, p in got)


def test_per_bus_households_must_match_the_bus_columns(tmp_path):
    load, pv, price = _frames()
    with pytest.raises(DataValidationError) as ei:
        read_user_year(*_write(tmp_path, load, pv, price), households_per_bus=[1, 2, 3])
    assert any("2 bus columns" in p and "3 load buses" in p for _, _, p in _issues(ei))


def test_naive_timestamps(tmp_path):
    load, pv, price = _frames()
    load["timestamp"] = [s[:-6] for s in load["timestamp"]]
    with pytest.raises(DataValidationError) as ei:
        read_user_year(*_write(tmp_path, load, pv, price))
    got = _issues(ei)
    assert any(f.endswith("load.csv") and c == "timestamp" and "naive" in p for f, c, p in got)


def test_naive_parquet_timestamps(tmp_path):
    load, pv, price = _frames()
    price["timestamp"] = pd.to_datetime([s[:-6] for s in price["timestamp"]])
    with pytest.raises(DataValidationError) as ei:
        read_user_year(*_write(tmp_path, load, pv, price, suffix="parquet"))
    assert any(f.endswith("price.parquet") and "naive" in p for f, _, p in _issues(ei))


def test_negative_load_and_non_numeric_values_are_all_reported(tmp_path):
    load, pv, price = _frames()
    load.loc[5, "bus_2_p_kw"] = -1.0
    pv["pv_p_kw_per_kwp"] = pv["pv_p_kw_per_kwp"].astype(object)
    pv.loc[7, "pv_p_kw_per_kwp"] = "n/a"
    price["price_eur_per_mwh"] = price["price_eur_per_mwh"].astype(object)
    price.loc[3, "price_eur_per_mwh"] = "12,5"
    with pytest.raises(DataValidationError) as ei:
        read_user_year(*_write(tmp_path, load, pv, price))
    got = _issues(ei)
    assert "bus_2_p_kw" in {c for _, c, p in got if "negative load" in p}
    assert {c for _, c, p in got if "non-numeric" in p} == {"pv_p_kw_per_kwp", "price_eur_per_mwh"}
    assert len(got) == 3
    assert "bus_2_p_kw" in str(ei.value)


def test_nan_runs_go_through_the_gap_rule(tmp_path):
    load, pv, price = _frames()
    load.loc[100:113, "bus_1_p_kw"] = np.nan  # 14 minutes on day 0: interpolated
    pv = pv.drop(index=range(1440 + 600, 1440 + 615))  # 15 missing rows on day 1: dropped
    ry = read_user_year(*_write(tmp_path, load, pv, price))
    assert ry.n_days == 1
    assert ry.gap_report.filled_minutes["p_load_kw"] == 14
    assert [str(d) for d in ry.gap_report.dropped_dates] == ["2015-06-02"]
    assert "pv_p_kw_per_kwp: 15 consecutive missing minutes" in ry.gap_report.dropped_days[0].reasons[0]
    ends = load["bus_1_p_kw"].iloc[[99, 114]]
    np.testing.assert_allclose(ry.p_load_kw[100:114, 0], np.interp(np.arange(100, 114), [99, 114], ends))


def test_no_day_left_is_an_error(tmp_path):
    load, pv, price = _frames()
    price.loc[[2, 30], "price_eur_per_mwh"] = np.nan
    with pytest.raises(DataValidationError, match="no day left"):
        read_user_year(*_write(tmp_path, load, pv, price))


def test_round_trip_parquet_with_reactive_power_and_hot_water(tmp_path):
    load, pv, price = _frames()
    load["bus_1_q_kvar"] = 0.1
    load["bus_2_q_kvar"] = 0.2
    pv["pv_q_kvar_per_kwp"] = -0.05
    a = read_user_year(*_write(tmp_path, load, pv, price))
    np.testing.assert_allclose(a.q_load_kvar[:, 1], 0.2)
    files = write_user_files(a, tmp_path / "out", fmt="parquet")
    hw = tmp_path / "hw.csv"
    pd.DataFrame({"hot_water_fraction": np.r_[np.zeros(6), np.ones(3), np.zeros(15)]}).to_csv(hw, index=False)
    b = read_user_year(files["load"], files["pv"], files["price"], hw)
    np.testing.assert_allclose(b.p_load_kw, a.p_load_kw)
    np.testing.assert_allclose(b.pv_q_kvar_per_kwp, -0.05)
    np.testing.assert_array_equal(b.day_start, a.day_start)
    assert b.hot_water_profile[6 * 60 : 9 * 60].sum() == pytest.approx(1.0)


def test_unknown_file_type(tmp_path):
    load, pv, price = _frames()
    paths = _write(tmp_path, load, pv, price)
    bad = tmp_path / "load.xlsx"
    bad.write_text("x")
    with pytest.raises(DataValidationError, match="unknown file type"):
        read_user_year(bad, paths[1], paths[2])


def test_wvm_spreads_measured_pv_over_the_buses(tmp_path):
    load, pv, price = _frames()
    rng = np.random.default_rng(5)
    day = pv["pv_p_kw_per_kwp"].to_numpy()
    pv["pv_p_kw_per_kwp"] = np.clip(day * rng.uniform(0.5, 1.1, day.size), 0.0, 1.0)  # a cloudy sensor
    paths = _write(tmp_path, load, pv, price)
    sites = [np.array([[0.0, 0.0]]), np.array([[300.0, 0.0]])]
    ry = load_user_year(*paths, site_positions_m=sites)
    assert ry.pv_minute_model == "wvm"
    bus = ry.pv_bus_p_kw_per_kwp
    assert bus.shape == (2 * 1440, 2) and not np.array_equal(bus[:, 0], bus[:, 1])
    measured = pv["pv_p_kw_per_kwp"].to_numpy()
    for j in range(2):  # every bus keeps the measured 15-minute energy
        np.testing.assert_allclose(
            bus[:, j].reshape(-1, 15).mean(axis=1),
            measured.reshape(-1, 15).mean(axis=1),
            rtol=1e-9,
            atol=1e-12,
        )
    np.testing.assert_allclose(ry.pv_p_kw_per_kwp, bus.mean(axis=1))
    with pytest.raises(DataValidationError, match="rooftop positions"):
        load_user_year(*paths)  # 2 buses, no feeder to place them
