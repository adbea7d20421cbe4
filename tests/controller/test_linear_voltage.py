"""controller.linear_voltage: hand-computed cases, an exact two-bus reference, sensitivity properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.errors import ProblemValidationError
from controller.linear_voltage import (
    V_RISE_MARGIN_PU,
    common_path_impedance_ohm,
    predict_rise_pu,
    safe_linearisation_pu,
    voltage_rise_rows,
    voltage_sensitivity,
)
from controller.network import RadialNetwork


def two_bus(r_ohm: float = 0.1, x_ohm: float = 0.05, **kw) -> RadialNetwork:
    return RadialNetwork([0, 1], [0], [1], [r_ohm], [x_ohm], slack_bus=0, **kw)


def exact_two_bus_v_pu(v0_pu: float, r_ohm: float, x_ohm: float, p_inj_kw: float, q_inj_kvar: float) -> float:
    """Voltage magnitude [p.u.] at the far bus of one line fed by an ideal source, constant-power injection
    (generator convention): the high-voltage root of ``w**2 - (w0 + 2 (r p + x q)) w + |z|^2 |s|^2 = 0``
    with ``w = v**2`` (from ``V1 = V0 + Z conj(S / V1)``), in per unit of 400 V and 1 kVA."""
    z_base = 400.0**2 / 1e3  # ohm at a 1 kVA base
    r, x = r_ohm / z_base, x_ohm / z_base
    p, q = p_inj_kw, q_inj_kvar  # [kVA base]
    b = v0_pu**2 + 2 * (r * p + x * q)
    c = (r * r + x * x) * (p * p + q * q)
    w = (b + np.sqrt(b * b - 4 * c)) / 2
    return float(np.sqrt(w))


def test_two_bus_by_hand():
    sens = voltage_sensitivity(two_bus(), v_lin_pu=1.0)
    # 0.1 ohm * 1e3 / 400**2 = 6.25e-4 p.u. per kW; 0.05 ohm -> 3.125e-4 p.u. per kvar.
    assert sens.r_pu_per_kw.tolist() == [[pytest.approx(6.25e-4)]]
    assert sens.x_pu_per_kvar.tolist() == [[pytest.approx(3.125e-4)]]
    rise = predict_rise_pu(sens, np.array([10.0]), np.array([-4.0]))
    assert rise.tolist() == [pytest.approx(10 * 6.25e-4 - 4 * 3.125e-4)]
    # The linearisation voltage divides the sensitivities.
    assert voltage_sensitivity(two_bus(), v_lin_pu=1.25).r_pu_per_kw[0, 0] == pytest.approx(5e-4)


@pytest.mark.parametrize(
    ("p_kw", "q_kvar"), [(0.5, 0.0), (5.0, 0.0), (20.0, 0.0), (20.0, -5.0), (-20.0, -6.0)]
)
def test_two_bus_against_the_exact_solution(p_kw, q_kvar):
    """The linear rise (v_lin = source voltage) bounds the exact one from above; the gap is second order."""
    v0 = 1.01
    sens = voltage_sensitivity(two_bus(), v_lin_pu=v0)
    lin = float(predict_rise_pu(sens, np.array([p_kw]), np.array([q_kvar]))[0])
    exact = exact_two_bus_v_pu(v0, 0.1, 0.05, p_kw, q_kvar) - v0
    assert lin >= exact
    assert lin - exact <= 2.0 * lin**2 + 1e-12  # second order in the rise


def test_two_bus_error_vanishes_at_small_injections():
    v0 = 1.01
    sens = voltage_sensitivity(two_bus(), v_lin_pu=v0)
    gaps = []
    for p_kw in (0.1, 1.0, 10.0):
        lin = float(predict_rise_pu(sens, np.array([p_kw]))[0])
        gaps.append(lin - (exact_two_bus_v_pu(v0, 0.1, 0.05, p_kw, 0.0) - v0))
    assert gaps[0] < 1e-7
    # Ten times the injection, about a hundred times the gap.
    assert 50 < gaps[1] / gaps[0] < 200 and 50 < gaps[2] / gaps[1] < 200


@settings(max_examples=200, deadline=None)
@given(
    r_ohm=st.floats(0.01, 0.3),
    x_ohm=st.floats(0.0, 0.1),
    p_kw=st.floats(-40.0, 80.0),
    q_kvar=st.floats(-20.0, 20.0),
    v0=st.floats(0.95, 1.05),
)
def test_safe_linearisation_never_misses_a_rise_at_the_limit(r_ohm, x_ohm, p_kw, q_kvar, v0):
    """Exact two-bus rise >= L implies linear rise >= L when linearised at v0 + L/2."""
    limit = 0.03
    assert safe_linearisation_pu(v0, limit) == pytest.approx(v0 + 0.015)
    sens = voltage_sensitivity(two_bus(r_ohm, x_ohm), v_lin_pu=safe_linearisation_pu(v0, limit))
    lin = float(predict_rise_pu(sens, np.array([p_kw]), np.array([q_kvar]))[0])
    exact = exact_two_bus_v_pu(v0, r_ohm, x_ohm, p_kw, q_kvar) - v0
    if exact >= limit:
        assert lin >= exact
    # Linearised at the source voltage the model bounds the rise at every injection.
    tangent = voltage_sensitivity(two_bus(r_ohm, x_ohm), v_lin_pu=v0)
    assert float(predict_rise_pu(tangent, np.array([p_kw]), np.array([q_kvar]))[0]) >= exact - 1e-12


def test_transformer_impedance_is_shared_by_every_path():
    net = two_bus(transformer_r_ohm=0.02, transformer_x_ohm=0.01)
    r_ohm, x_ohm = common_path_impedance_ohm(net)
    assert r_ohm.tolist() == [[pytest.approx(0.12)]] and x_ohm.tolist() == [[pytest.approx(0.06)]]
    sens = voltage_sensitivity(net, node_ids=[0, 1], v_lin_pu=1.0)
    # The busbar (slack) rises over the transformer alone.
    assert sens.r_pu_per_kw[:, 0].tolist() == [pytest.approx(0.02e3 / 400**2), pytest.approx(0.12e3 / 400**2)]
    # Without a transformer the busbar does not move.
    assert voltage_sensitivity(two_bus(), node_ids=[0], v_lin_pu=1.0).r_pu_per_kw.tolist() == [[0.0]]


def test_shared_path_on_a_branched_feeder():
    # 0-1-2-3 and 2-4; r: 0.02, 0.01, 0.015, 0.03 ohm.
    net = RadialNetwork([0, 1, 2, 3, 4], [0, 1, 2, 2], [1, 2, 3, 4], [0.02, 0.01, 0.015, 0.03], [0.01] * 4, 0)
    r_ohm, _ = common_path_impedance_ohm(net)
    expected = np.array(
        [
            [0.02, 0.02, 0.02, 0.02],
            [0.02, 0.03, 0.03, 0.03],
            [0.02, 0.03, 0.045, 0.03],
            [0.02, 0.03, 0.03, 0.06],
        ]
    )
    np.testing.assert_allclose(r_ohm, expected, rtol=1e-12)


def test_shapes_and_input_errors():
    net = RadialNetwork([0, 1, 2], [0, 1], [1, 2], [0.1, 0.1], [0.0, 0.05], 0)
    sens = voltage_sensitivity(net, node_ids=[2], v_lin_pu=1.0)
    assert sens.r_pu_per_kw.shape == (1, 2) and sens.n_nodes == 1 and sens.n_bus == 2
    assert predict_rise_pu(sens, np.zeros((5, 2))).shape == (5, 1)
    assert predict_rise_pu(sens, np.zeros(2)).shape == (1,)
    with pytest.raises(ProblemValidationError, match="p_inj_kw"):
        predict_rise_pu(sens, np.zeros((5, 3)))
    with pytest.raises(ProblemValidationError, match="q_inj_kvar"):
        predict_rise_pu(sens, np.zeros((5, 2)), np.zeros((4, 2)))
    with pytest.raises(ProblemValidationError, match="NaN"):
        predict_rise_pu(sens, np.array([np.nan, 0.0]))
    with pytest.raises(ProblemValidationError) as err:
        voltage_sensitivity(net, node_ids=[2, 9], v_lin_pu=0.0)
    assert {i.field for i in err.value.issues} == {"node_ids[1]", "v_lin_pu"}


def test_voltage_rise_rows():
    net = RadialNetwork([0, 1, 2], [0, 1], [1, 2], [0.1, 0.1], [0.02, 0.02], 0)
    sens = voltage_sensitivity(net, node_ids=[2], v_lin_pu=1.0)
    p_fc = np.array([[10.0, 10.0], [0.0, -3.0]])  # two steps of PV minus load [kW]
    rows = voltage_rise_rows(net, sens, p_fc, controlled_bus_ids=[2, 1, 2])
    k = 1e3 / 400**2
    assert rows.coef_pu_per_kw.tolist() == [
        [pytest.approx(0.2 * k), pytest.approx(0.1 * k), pytest.approx(0.2 * k)]
    ]
    np.testing.assert_allclose(rows.const_pu[:, 0], [(0.1 * 10 + 0.2 * 10) * k, -0.2 * 3 * k])
    assert rows.limit_pu.tolist() == [pytest.approx(0.03 - V_RISE_MARGIN_PU)]
    assert rows.controlled_bus_ids.tolist() == [2, 1, 2]
    # A heater of 5 kW at bus 2 (injection -5 kW) in step 0: the row's left side equals the predicted rise.
    lhs = rows.const_pu[0] + rows.coef_pu_per_kw @ np.array([-5.0, 0.0, 0.0])
    np.testing.assert_allclose(lhs, predict_rise_pu(sens, np.array([10.0, 5.0])))
    with pytest.raises(ProblemValidationError) as err:
        voltage_rise_rows(net, sens, p_fc, [0], margin_pu=-1.0)
    assert [i.field for i in err.value.issues] == ["margin_pu"]
    with pytest.raises(ProblemValidationError, match="bus_ids"):
        voltage_rise_rows(net, sens, p_fc, [7])
    other = RadialNetwork([0, 1, 3], [0, 1], [1, 3], [0.1, 0.1], [0.02, 0.02], 0)
    with pytest.raises(ProblemValidationError) as err:
        voltage_rise_rows(other, sens, p_fc, [1])
    assert [i.field for i in err.value.issues] == ["sens.bus_ids"]


@st.composite
def radial_networks(draw):
    """Random radial networks: bus k > 0 hangs on a random earlier bus."""
    n = draw(st.integers(2, 12))
    parents = [draw(st.integers(0, k - 1)) for k in range(1, n)]
    r = draw(st.lists(st.floats(0.001, 0.2), min_size=n - 1, max_size=n - 1))
    x = draw(st.lists(st.floats(0.0, 0.1), min_size=n - 1, max_size=n - 1))
    return RadialNetwork(list(range(n)), parents, list(range(1, n)), r, x, 0)


@settings(max_examples=60, deadline=None)
@given(radial_networks())
def test_sensitivity_properties(net):
    """Symmetric, non-negative, each column largest on its diagonal, and R_ii = path resistance."""
    sens = voltage_sensitivity(net, v_lin_pu=1.0)
    r = sens.r_pu_per_kw
    np.testing.assert_allclose(r, r.T, rtol=1e-12, atol=0)
    assert np.all(r >= 0) and np.all(np.diag(r) > 0) and np.all(sens.x_pu_per_kvar >= 0)
    assert np.all(np.diag(r)[None, :] >= r - 1e-15)
    path_r = net.path_incidence @ net.line_r_ohm * 1e3 / 400**2
    np.testing.assert_allclose(np.diag(r), path_r, rtol=1e-12)
    # Buses on different outgoing feeders share no path.
    f = net.feeder_of_bus[1:]
    assert np.all(r[f[:, None] != f[None, :]] == 0)
