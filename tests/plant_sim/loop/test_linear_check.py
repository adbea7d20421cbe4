import numpy as np
import pytest

from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.loop.linear_check import combine, linear_rise_in_violations


@pytest.fixture(scope="module")
def feeder():
    return load_reference_feeder()


def test_the_linear_model_tracks_the_ac_rise_in_the_minutes_over_the_limit(feeder):
    n = feeder.n_load_bus
    export_kw = np.linspace(0.0, 12.0, 40)[:, None] * np.ones((1, n))  # from nothing to heavy backflow
    res = PowerFlowEngine(feeder).run(-export_kw)
    rise = np.asarray(res.max_rise_pu, dtype=float)
    over = rise > 0.03
    assert 0 < over.sum() < rise.size  # some minutes on each side of the limit
    got = linear_rise_in_violations(export_kw, rise, feeder)
    assert got["minutes"] == int(over.sum())
    # LinDistFlow at the safe linearisation: within 0.1 % of the rise up to 4 %, on the safe side
    assert 0.0 < got["max_abs_error_pu"] < 0.001
    assert got["p99_abs_error_pu"] <= got["max_abs_error_pu"]
    assert got["max_under_prediction_pu"] == 0.0 and got["mean_error_pu"] > 0
    assert got["predicted_over_limit"] == got["minutes"]
    # a wrong injection (no export at all) predicts no rise: the error is the whole rise
    zero = linear_rise_in_violations(np.zeros_like(export_kw), rise, feeder)
    assert zero["max_under_prediction_pu"] == pytest.approx(rise.max(), rel=1e-6)
    assert zero["predicted_over_limit"] == 0


def test_no_minute_over_the_limit_reports_no_error_and_blocks_combine(feeder):
    n = feeder.n_load_bus
    none = linear_rise_in_violations(np.zeros((3, n)), np.zeros(3), feeder)
    assert none["minutes"] == 0 and none["max_abs_error_pu"] is None
    some = {
        "minutes": 4,
        "max_abs_error_pu": 0.002,
        "p99_abs_error_pu": 0.0015,
        "mean_error_pu": 0.001,
        "max_under_prediction_pu": 0.0005,
        "predicted_over_limit": 3,
    }
    other = some | {
        "minutes": 1,
        "max_abs_error_pu": 0.003,
        "mean_error_pu": -0.004,
        "predicted_over_limit": 1,
    }
    both = combine([none, some, other])
    assert both["minutes"] == 5 and both["max_abs_error_pu"] == 0.003 and both["predicted_over_limit"] == 4
    assert both["mean_error_pu"] == pytest.approx((4 * 0.001 - 0.004) / 5)
    assert combine([none, none])["minutes"] == 0
