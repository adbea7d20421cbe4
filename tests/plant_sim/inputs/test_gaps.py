"""Missing-data rule (paper II.B): interpolate gaps < 15 min, drop days with a gap >= 15 min."""

import numpy as np
import pytest

from plant_sim.inputs.gaps import apply_gap_rule, interpolate_short_gaps, nan_runs

N_DAYS = 3
DAY0 = np.datetime64("2015-03-01T00:00", "m")
DAYS = DAY0 + np.arange(N_DAYS) * np.timedelta64(1, "D")


def _ramp(n_days: int = N_DAYS) -> np.ndarray:
    return np.arange(n_days * 1440, dtype=float) * 0.5 + 3.0


def _with_gap(start: int, length: int) -> np.ndarray:
    x = _ramp()
    x[start : start + length] = np.nan
    return x


def test_nan_runs():
    m = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool)
    s, ln = nan_runs(m)
    assert s.tolist() == [0, 4, 6]
    assert ln.tolist() == [2, 1, 3]
    s, ln = nan_runs(np.zeros(5, dtype=bool))
    assert s.size == 0 and ln.size == 0


def test_14_minutes_interpolated_exactly_on_a_ramp():
    x = _with_gap(1440 + 600, 14)
    out, keep, rep = apply_gap_rule({"p": (x, 1)}, DAYS)
    assert keep.all()
    np.testing.assert_allclose(out["p"], _ramp())
    assert rep.filled_minutes["p"] == 14
    assert rep.n_dropped == 0


def test_15_minutes_drop_the_day():
    x = _with_gap(1440 + 600, 15)
    out, keep, rep = apply_gap_rule({"p": (x, 1)}, DAYS)
    assert keep.tolist() == [True, False, True]
    assert out["p"].shape == (2 * 1440,)
    assert not np.isnan(out["p"]).any()
    assert rep.dropped_dates.tolist() == [np.datetime64("2015-03-02", "D")]
    assert "15 consecutive missing minutes" in rep.dropped_days[0].reasons[0]
    assert "2015-03-02T10:00" in rep.dropped_days[0].reasons[0]
    assert rep.filled_minutes["p"] == 0


def test_long_gap_spanning_midnight_drops_both_days():
    x = _with_gap(1440 - 8, 16)  # 23:52 .. 00:07
    _, keep, rep = apply_gap_rule({"p": (x, 1)}, DAYS)
    assert keep.tolist() == [False, False, True]
    assert rep.n_dropped == 2


def test_short_gap_spanning_midnight_is_interpolated_across_days():
    x = _with_gap(1440 - 7, 14)
    out, keep, rep = apply_gap_rule({"p": (x, 1)}, DAYS)
    assert keep.all()
    np.testing.assert_allclose(out["p"], _ramp())
    assert rep.filled_minutes["p"] == 14


@pytest.mark.parametrize("where", ["start", "end"])
def test_short_gap_at_the_edges_is_filled_with_the_neighbour(where):
    x = _ramp()
    if where == "start":
        x[:10] = np.nan
        expected = x[10]
        sl = slice(0, 10)
    else:
        x[-10:] = np.nan
        expected = x[-11]
        sl = slice(-10, None)
    out, keep, rep = apply_gap_rule({"p": (x, 1)}, DAYS)
    assert keep.all()
    np.testing.assert_allclose(out["p"][sl], expected)
    assert rep.filled_minutes["p"] == 10


@pytest.mark.parametrize("where", ["start", "end"])
def test_long_gap_at_the_edges_drops_the_edge_day(where):
    x = _ramp()
    if where == "start":
        x[:15] = np.nan
    else:
        x[-15:] = np.nan
    _, keep, _ = apply_gap_rule({"p": (x, 1)}, DAYS)
    assert keep.tolist() == ([False, True, True] if where == "start" else [True, True, False])


def test_coarser_series_count_in_minutes_and_any_series_drops():
    p = _ramp()
    price = np.arange(N_DAYS * 24, dtype=float)
    price[24 + 5] = np.nan  # one missing hour on day 1 = 60 minutes
    load15 = np.ones((N_DAYS * 96, 2))
    load15[2 * 96 + 3, 1] = np.nan  # one missing 15-min value on day 2, second column
    out, keep, rep = apply_gap_rule({"p": (p, 1), "price": (price, 60), "load": (load15, 15)}, DAYS)
    assert keep.tolist() == [True, False, False]
    assert out["price"].shape == (24,)
    assert out["load"].shape == (96, 2)
    assert out["p"].shape == (1440,)
    reasons = " ".join(r for d in rep.dropped_days for r in d.reasons)
    assert "price: 60 consecutive" in reasons
    assert "load[1]: 15 consecutive" in reasons


def test_two_dimensional_interpolation_is_per_column():
    x = np.tile(np.arange(20.0)[:, None], (1, 2))
    x[5:8, 0] = np.nan
    y, m = interpolate_short_gaps(x, 15)
    np.testing.assert_allclose(y[:, 0], np.arange(20.0))
    assert m[:, 0].sum() == 3 and m[:, 1].sum() == 0


def test_wrong_length_is_rejected():
    with pytest.raises(ValueError, match="expected"):
        apply_gap_rule({"p": (np.zeros(100), 1)}, DAYS)
