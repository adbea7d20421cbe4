import numpy as np
import pytest

from plant_sim.studies.backflow_limit import backflow_limit_from_samples


def test_limit_is_least_negative_violating_power():
    p = np.array([50.0, -100.0, -160.4, -170.0, -155.2, -120.0])
    rise = np.array([0.0, 0.02, 0.031, 0.035, 0.0305, 0.025])
    res = backflow_limit_from_samples(p, rise)
    # violating minutes: -160.4, -170.0, -155.2 -> least negative -155.2, rounded towards zero
    assert res.p_min_kw == -155.0
    assert res.n_violating_minutes == 3
    assert res.p_transformer_min_kw == -170.0
    # every minute above the limit is within the rise limit
    assert np.all(rise[p > res.p_min_kw] <= 0.03)


def test_no_violation_is_an_error():
    with pytest.raises(ValueError, match="simulate higher"):
        backflow_limit_from_samples(np.array([-10.0, 5.0]), np.array([0.01, 0.0]))


def test_bad_input_is_an_error():
    with pytest.raises(ValueError, match="finite"):
        backflow_limit_from_samples(np.array([np.nan, 5.0]), np.array([0.04, 0.0]))
    with pytest.raises(ValueError, match="values"):
        backflow_limit_from_samples(np.array([1.0, 5.0]), np.array([0.04]))


def test_a_feeder_head_without_any_violation_gets_the_lowest_power_seen():
    from plant_sim.studies.backflow_limit import _head_limit

    safe = _head_limit(np.array([-40.2, -10.0, 5.0]), np.array([0.02, 0.01, 0.0]), 0.03, 0.0)
    assert safe.p_min_kw == -40.0 and safe.n_violating_minutes == 0  # rounded towards zero
    bad = _head_limit(np.array([-80.0, -60.5, 5.0]), np.array([0.035, 0.031, 0.0]), 0.03, 0.0)
    assert (
        bad.p_min_kw
        == backflow_limit_from_samples(np.array([-80.0, -60.5, 5.0]), np.array([0.035, 0.031, 0.0])).p_min_kw
    )


def test_a_feeder_head_that_never_exported_gets_a_zero_limit():
    """A feeder with loads only: the lowest power seen is an import; its limit is 0 kW, not that import."""
    from plant_sim.studies.backflow_limit import _head_limit

    only_load = _head_limit(np.array([1.2, 4.0, 9.5]), np.array([0.0, 0.001, 0.002]), 0.03, 0.0)
    assert only_load.p_min_kw == 0.0 and only_load.p_transformer_min_kw == 1.2
