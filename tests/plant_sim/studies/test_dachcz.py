"""DACHCZ hosting capacity: hand-solvable feeder, the reference feeder, penetration conversion."""

from __future__ import annotations

import numpy as np
import pytest

from plant_sim.grid.feeder_io import feeder_from_dict, load_reference_feeder
from plant_sim.studies.dachcz import (
    dachcz_hosting_capacity,
    kwp_per_household_at_penetration,
    max_rise_at,
    penetration,
)


def one_line_feeder(r_ohm: float) -> dict:
    return {
        "slack": {"bus": 0, "v_pu": 1.01},
        "buses": [{"id": 0}, {"id": 1, "households": 5, "pv_share": 1.0}],
        "lines": [
            {
                "id": 1,
                "from_bus": 0,
                "to_bus": 1,
                "r_ohm_per_km": r_ohm,
                "x_ohm_per_km": 0.0,
                "i_max_a": 400,
                "length_km": 1.0,
            }
        ],
    }


def test_one_line_hand_solution():
    # Pure R, PV P at the end, no load: V2 (V2 - V1) = P R with V1 = 404 V, V2 = 416 V (3 % rise over 1.01).
    r_ohm = 0.1
    result = dachcz_hosting_capacity(feeder_from_dict(one_line_feeder(r_ohm)))
    expected_kwp = 416.0 * 12.0 / r_ohm / 1e3
    assert result.kwp_total == pytest.approx(expected_kwp, abs=1e-5)
    assert result.kwp_per_household == pytest.approx(expected_kwp / 5, abs=1e-5)
    assert result.max_rise_pu == pytest.approx(0.03, abs=1e-9)


def test_reference_feeder_capacity():
    feeder = load_reference_feeder()
    result = dachcz_hosting_capacity(feeder)
    assert result.kwp_per_pv_bus == pytest.approx(8.65, abs=0.01)
    assert result.kwp_per_household == pytest.approx(0.865, abs=0.001)
    np.testing.assert_allclose(result.kwp_per_bus, result.kwp_per_pv_bus)
    assert result.kwp_per_bus.shape == (20,)
    assert result.max_rise_pu == pytest.approx(0.03, abs=1e-8)
    # the paper's 28.57 % with the paper's capacity factor and consumption
    assert result.penetration(0.0983, 2607.0) == pytest.approx(0.2857, abs=0.003)


def test_rise_is_monotonic_in_kwp():
    feeder = load_reference_feeder()
    rise = max_rise_at(feeder, np.array([0.0, 50.0, 100.0, 173.0, 300.0]))
    assert rise[0] == pytest.approx(0.0, abs=1e-4)
    assert (np.diff(rise) > 0).all()


def test_penetration_round_trip():
    assert penetration(0.865, 0.0983, 2607.0) == pytest.approx(0.865 * 8760 * 0.0983 / 2607.0)
    assert kwp_per_household_at_penetration(penetration(1.2, 0.1, 2500.0), 0.1, 2500.0) == pytest.approx(1.2)


def test_feeder_without_pv_is_rejected():
    d = one_line_feeder(0.1)
    d["buses"][1]["pv_share"] = 0.0
    with pytest.raises(ValueError, match="no PV"):
        dachcz_hosting_capacity(feeder_from_dict(d))
