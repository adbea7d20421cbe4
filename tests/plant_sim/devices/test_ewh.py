"""Tests of the minute-resolution EWH physics (plant_sim.devices.ewh)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from plant_sim.devices import ewh

P = ewh.DEFAULT_EWH_PARAMS
E_MIN = P.p_rated_kw / 60.0  # energy of one minute at rated power [kWh]


def two_peak_profile() -> np.ndarray:
    """A morning and evening draw shape, minute fractions summing to 1."""
    hourly = np.full(24, 0.5)
    hourly[6:9] = 4.0
    hourly[18:22] = 3.0
    minute = np.repeat(hourly, 60)
    return minute / minute.sum()


PROFILE = two_peak_profile()


def assert_balance(soc0: np.ndarray, r: ewh.EwhStepResult, draw: np.ndarray) -> None:
    """SoC_end - SoC_start = consumed - drawn + unmet, per minute and in total."""
    per_minute = np.diff(r.soc_kwh, axis=0) - (r.e_kwh - draw + r.unmet_kwh)
    assert np.allclose(per_minute, 0.0, atol=1e-12)
    total = r.soc_end_kwh - soc0 - (r.e_kwh.sum(axis=0) - draw.sum(axis=0) + r.unmet_kwh.sum(axis=0))
    assert np.allclose(total, 0.0, atol=1e-9)


# --- parameters and profiles -----------------------------------------------------------------------------


def test_reference_parameters() -> None:
    assert P.p_rated_kw == 4.5
    assert np.isclose(P.demand_kwh_per_day, 10.3)
    assert np.isclose(P.capacity_kwh, 10.3)  # 24 h of the bus's average demand
    assert np.isclose(dataclasses.replace(P, storage_h=12.0).capacity_kwh, 5.15)
    assert np.isclose(ewh.ewh_capacity_kwh(np.array([10.3, 20.6]), 24.0)[1], 20.6)


def test_draw_per_minute_and_per_step_sum_to_the_demand() -> None:
    demand = np.array([10.3, 5.0, 0.0])
    minute = ewh.draw_kwh_1min(PROFILE, demand)
    assert minute.shape == (1440, 3)
    assert np.allclose(minute.sum(axis=0), demand)
    steps = ewh.draw_kwh_per_step(PROFILE, demand, dt_min=10)
    assert steps.shape == (144, 3)
    assert np.allclose(steps.sum(axis=0), demand)
    assert np.allclose(steps[:, 0], minute[:, 0].reshape(144, 10).sum(axis=1))
    assert ewh.draw_kwh_per_step(PROFILE, 10.3).shape == (144,)
    # the morning peak is where the profile puts it
    assert steps[42, 0] > 5 * steps[12, 0]


def test_profile_validation() -> None:
    with pytest.raises(ValueError):
        ewh.draw_kwh_1min(PROFILE * 2, 10.3)
    with pytest.raises(ValueError):
        ewh.draw_kwh_1min(PROFILE[:1439], 10.3)
    with pytest.raises(ValueError):
        ewh.draw_kwh_per_step(PROFILE, 10.3, dt_min=7)


def test_initial_soc_seeded_and_in_range() -> None:
    cap = np.full(2000, 10.3)
    a = ewh.initial_soc_kwh(cap, 5)
    assert np.array_equal(a, ewh.initial_soc_kwh(cap, np.random.default_rng(5)))
    assert not np.array_equal(a, ewh.initial_soc_kwh(cap, 6))
    assert np.all(a >= 0.2 * 10.3) and np.all(a <= 0.8 * 10.3)
    assert a.min() < 0.25 * 10.3 and a.max() > 0.75 * 10.3  # uniform over the whole range
    with pytest.raises(ValueError):
        ewh.initial_soc_kwh(cap, 1, low_frac=0.9, high_frac=0.5)


def test_steps_to_minutes_holds_each_step() -> None:
    steps = np.array([[True, False], [False, True]])
    minutes = ewh.steps_to_minutes(steps, 10)
    assert minutes.shape == (20, 2)
    assert minutes[:10, 0].all() and not minutes[10:, 0].any()
    assert not minutes[:10, 1].any() and minutes[10:, 1].all()


# --- the step function -----------------------------------------------------------------------------------


def test_plain_heating_and_drawing() -> None:
    soc0 = np.array([5.0, 5.0])
    cmd = np.zeros((60, 2), dtype=bool)
    cmd[:, 0] = True
    draw = np.full((60, 2), 0.01)
    r = ewh.ewh_step(soc0, cmd, draw)
    assert r.soc_kwh.shape == (61, 2)
    assert np.isclose(r.soc_end_kwh[0], 5.0 + 4.5 - 0.6)
    assert np.isclose(r.soc_end_kwh[1], 5.0 - 0.6)
    assert np.allclose(r.p_kw[:, 0], 4.5) and np.all(r.p_kw[:, 1] == 0)
    assert np.array_equal(r.on, cmd)
    assert not r.forced_on.any() and np.all(r.unmet_kwh == 0)
    assert_balance(soc0, r, draw)


def test_full_tank_stops_heating_and_reports_consumed_energy() -> None:
    cap = 10.3
    soc0 = np.array([cap - 0.1])
    cmd = np.ones((10, 1), dtype=bool)
    draw = np.zeros((10, 1))
    draw[5:] = 0.02
    r = ewh.ewh_step(soc0, cmd, draw, capacity_kwh=cap)
    assert np.isclose(r.e_kwh[0, 0], E_MIN)  # 0.075 kWh fits
    assert np.isclose(r.e_kwh[1, 0], 0.025)  # the thermostat stops within the minute
    assert np.allclose(r.e_kwh[2:5, 0], 0.0)  # full, nothing drawn
    assert np.allclose(r.e_kwh[5:, 0], 0.02)  # full: the heater covers the draw only
    assert np.isclose(r.p_kw[1, 0], 0.025 * 60)
    assert np.all(r.soc_kwh <= cap + 1e-12)
    assert np.isclose(r.soc_end_kwh[0], cap)
    assert not r.on[2:5, 0].any() and r.on[5:, 0].all()
    assert_balance(soc0, r, draw)


def test_safety_thermostat_forces_on_and_is_counted() -> None:
    soc0 = np.array([0.05, 0.05])
    cmd = np.zeros((5, 2), dtype=bool)
    cmd[:, 1] = True
    draw = np.full((5, 2), 0.03)
    r = ewh.ewh_step(soc0, cmd, draw)
    # heater 0: 0.05 -> 0.02, then 0.02 - 0.03 < 0 -> forced on at rated power in minute 1
    assert not r.forced_on[0, 0] and r.forced_on[1, 0]
    assert np.isclose(r.soc_kwh[2, 0], 0.02 + E_MIN - 0.03)
    assert r.forced_on_minutes[0] >= 1
    assert r.forced_on_minutes[1] == 0  # commanded on: never forced
    assert np.all(r.soc_kwh >= 0)
    assert np.all(r.unmet_hot_water_kwh == 0)
    assert_balance(soc0, r, draw)


def test_soc_min_threshold_of_the_safety_thermostat() -> None:
    soc0 = np.array([2.0])
    cmd = np.zeros((60, 1), dtype=bool)
    draw = np.full((60, 1), 0.02)
    r = ewh.ewh_step(soc0, cmd, draw, soc_min_kwh=1.5)
    assert r.forced_on.any()
    assert np.all(r.soc_kwh[1:] >= 1.5 - 0.02 - 1e-12)
    assert_balance(soc0, r, draw)


def test_unmet_energy_when_the_draw_exceeds_what_the_heater_can_give() -> None:
    soc0 = np.array([0.01])
    cmd = np.zeros((3, 1), dtype=bool)
    draw = np.full((3, 1), 0.2)  # > stored heat + one minute at 4.5 kW
    r = ewh.ewh_step(soc0, cmd, draw)
    assert r.forced_on.all()
    assert np.allclose(r.soc_kwh[1:], 0.0)
    assert np.isclose(r.unmet_kwh[0, 0], 0.2 - 0.01 - E_MIN)
    assert np.isclose(r.unmet_hot_water_kwh[0], 0.2 * 3 - 0.01 - 3 * E_MIN)
    assert_balance(soc0, r, draw)


def test_one_minute_and_many_minutes_agree() -> None:
    rng = np.random.default_rng(1)
    n = 6
    soc0 = ewh.initial_soc_kwh(np.full(n, 10.3), rng)
    cmd = rng.random((120, n)) < 0.3
    draw = ewh.draw_kwh_1min(PROFILE, np.full(n, 10.3))[400:520] * 20  # heavy draws: events happen
    whole = ewh.ewh_step(soc0, cmd, draw)
    soc = soc0
    for k in range(120):
        one = ewh.ewh_step(soc, cmd[k : k + 1], draw[k : k + 1])
        assert np.allclose(one.e_kwh[0], whole.e_kwh[k], atol=1e-12)
        assert np.array_equal(one.forced_on[0], whole.forced_on[k])
        soc = one.soc_end_kwh
    assert np.allclose(soc, whole.soc_end_kwh, atol=1e-9)
    assert whole.forced_on.any()


@pytest.mark.parametrize("soc_min_kwh", [0.0, 2.0])
@pytest.mark.parametrize("on_share", [0.12, 0.6])
def test_fast_path_equals_the_loop(on_share, soc_min_kwh) -> None:
    """Cumulative sums, clipped runs and the minute loop give the same heaters (to rounding)."""
    rng = np.random.default_rng(2)
    n = 8
    soc0 = ewh.initial_soc_kwh(np.full(n, 10.3), rng, low_frac=0.3)
    # runs of 1-60 minutes of constant command: full tanks, long off runs into the safety thermostat
    lengths = rng.integers(1, 60, size=(200, n))
    cmd = np.stack([np.repeat(rng.random(200) < on_share, lengths[:, j])[:1440] for j in range(n)], axis=1)
    draw = ewh.draw_kwh_1min(PROFILE, np.full(n, 10.3)) * rng.uniform(0.5, 3.0, (1, n))
    fast = ewh.ewh_step(soc0, cmd, draw, soc_min_kwh=soc_min_kwh)
    args = (np.full(n, 10.3), np.full(n, E_MIN), np.full(n, soc_min_kwh), 1.0)
    loop = ewh._ewh_step_loop(soc0, cmd, draw, *args)
    for name in ("soc_kwh", "e_kwh", "p_kw", "unmet_kwh"):
        np.testing.assert_allclose(getattr(fast, name), getattr(loop, name), rtol=0, atol=1e-12, err_msg=name)
    for name in ("on", "forced_on"):
        assert np.array_equal(getattr(fast, name), getattr(loop, name)), name
    assert np.all(fast.soc_kwh <= 10.3) and np.all(fast.soc_kwh >= 0.0)
    assert (fast.soc_kwh == 10.3).any()  # the clipped runs were exercised
    if on_share < 0.5:
        assert fast.forced_on.any()  # and the minute-by-minute fallback of the safety thermostat


def test_commanded_states_applied_except_thermostat_cases() -> None:
    rng = np.random.default_rng(3)
    n = 20
    cap = np.full(n, 10.3)
    soc = ewh.initial_soc_kwh(cap, rng)
    draw = ewh.draw_kwh_1min(PROFILE, np.full(n, 10.3))
    cmd = ewh.steps_to_minutes(rng.random((144, n)) < np.linspace(0.0, 0.4, n))  # from starved to overfed
    r = ewh.ewh_step(soc, cmd, draw)
    differs = r.on != cmd
    full_before = np.isclose(r.soc_kwh[1:], cap)  # the tank was full at the end of such a minute
    assert np.all(full_before[differs & cmd])  # on commanded but not heating: only when full
    assert np.array_equal(differs & ~cmd, r.forced_on)  # heating without command: only forced
    reduced = cmd & r.on & (r.e_kwh < E_MIN - 1e-12)
    assert np.all(full_before[reduced])  # partial minutes also only at full tank
    assert reduced.any() and r.forced_on.any()  # both thermostat cases occur in this day
    assert_balance(soc, r, draw)


def test_day_of_reference_heater_delivers_all_hot_water_on_a_night_schedule() -> None:
    # heating 2.5 h at night covers the 10.3 kWh/day; no forced minutes, no unmet energy
    cap = np.full(3, 10.3)
    soc = np.full(3, 5.0)
    draw = ewh.draw_kwh_1min(PROFILE, np.full(3, 10.3))
    for _ in range(5):
        cmd = np.zeros((1440, 3), dtype=bool)
        cmd[60 : 60 + 150] = True
        r = ewh.ewh_step(soc, cmd, draw, capacity_kwh=cap)
        assert np.all(r.unmet_hot_water_kwh == 0)
        assert_balance(soc, r, draw)
        soc = r.soc_end_kwh
    assert np.all(soc > 0)


def test_input_validation() -> None:
    with pytest.raises(ValueError):
        ewh.ewh_step(np.array([11.0]), np.zeros((1, 1), bool), np.zeros((1, 1)))
    with pytest.raises(ValueError):
        ewh.ewh_step(np.array([1.0, 2.0]), np.zeros((3, 1), bool), np.zeros((3, 1)))
    with pytest.raises(ValueError):
        ewh.ewh_step(np.array([1.0]), np.zeros((3, 1), bool), np.full((3, 1), -0.1))
    with pytest.raises(ValueError):
        ewh.EwhParams(soc_init_low_frac=0.9, soc_init_high_frac=0.1)
    with pytest.raises(ValueError):
        ewh.EwhParams(soc_min_kwh=20.0)


# --- property tests --------------------------------------------------------------------------------------


@st.composite
def step_inputs(draw: st.DrawFn) -> tuple[np.ndarray, ...]:
    n = draw(st.integers(1, 5))
    m = draw(st.integers(1, 90))
    cap = draw(hnp.arrays(float, n, elements=st.floats(0.0, 20.0)))
    frac = draw(hnp.arrays(float, n, elements=st.floats(0.0, 1.0)))
    cmd = draw(hnp.arrays(bool, (m, n)))
    draws = draw(hnp.arrays(float, (m, n), elements=st.floats(0.0, 0.3)))
    p_rated = draw(st.floats(0.0, 10.0))
    soc_min_frac = draw(st.floats(0.0, 0.5))
    return cap * frac, cmd, draws, cap, np.full(n, p_rated), cap * soc_min_frac


@settings(max_examples=150, deadline=None)
@given(step_inputs())
def test_ewh_invariants(inputs: tuple[np.ndarray, ...]) -> None:
    soc0, cmd, draw, cap, p_rated, soc_min = inputs
    r = ewh.ewh_step(soc0, cmd, draw, capacity_kwh=cap, p_rated_kw=p_rated, soc_min_kwh=soc_min)
    e_rated = p_rated / 60.0
    assert np.all(r.soc_kwh >= 0.0) and np.all(r.soc_kwh <= cap + 1e-12)
    assert np.all(r.e_kwh >= 0.0) and np.all(r.e_kwh <= e_rated + 1e-12)
    assert np.all(r.unmet_kwh >= 0.0)
    assert_balance(soc0, r, draw)
    # forced only when commanded off; heating without command only when forced
    assert not np.any(r.forced_on & cmd)
    assert not np.any(r.on & ~cmd & ~r.forced_on)
    # commanded on, not heating at full power: only when the tank ends the minute full
    partial = cmd & (r.e_kwh < e_rated - 1e-12)
    assert np.all(np.isclose(r.soc_kwh[1:][partial], np.broadcast_to(cap, r.e_kwh.shape)[partial]))
    # unmet energy only when the heater gave its rated energy and the tank is empty
    short = r.unmet_kwh > 0
    assert np.all(r.soc_kwh[1:][short] == 0.0)
    assert np.allclose(r.e_kwh[short], np.broadcast_to(e_rated, r.e_kwh.shape)[short])
