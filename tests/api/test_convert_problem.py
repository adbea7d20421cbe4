"""api.convert.problem: a request and its feeder's configuration as the controller's problem."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from api import schemas as s
from api.convert.problem import LastAnswer, check_request, horizon, mip_start, on_before, previous_plan
from api.problems import InvalidInput
from tests.api.conftest import PRICES, TZ, at_hour
from tests.api.helpers import built, feeder, local, request

UTC = dt.UTC


def test_the_problem_carries_the_request_and_the_feeder():
    body, cfg = request(8, soc_kwh=11.0), feeder()
    b = built(body, route="highs", deadline_s=3.0)
    p = b.problem
    assert (p.start_step, p.n_steps) == (48, 96)
    np.testing.assert_array_equal(p.price_eur_per_mwh, np.repeat(PRICES, 6)[48:])
    np.testing.assert_array_equal(p.p_load_kw, body.p_load_forecast_kw)
    assert [g.soc_kwh for g in p.ewh_groups] == [11.0, 11.0]
    np.testing.assert_array_equal(p.ewh_groups[0].draw_kwh, cfg.ewh_groups[0].draw_profile_kwh[48:])
    # the terminal SoC defaults to the profile's first step [kWh]
    assert p.ewh_groups[0].soc_terminal_min_kwh == cfg.ewh_groups[0].draw_profile_kwh[0]
    assert [g.control.value for g in p.pv_groups] == ["ramp", "on_off"]
    np.testing.assert_array_equal(p.pv_groups[1].p_forecast_kw, body.pv_forecasts[1].p_kw)
    assert (p.p_min_kw, p.p_max_kw, p.c_sw_eur, p.ignore_grid) == (-60.0, 220.0, 0.01, False)
    assert [g.on_before for g in p.ewh_groups] == [False, False]
    assert b.options.route == "highs" and b.options.time_limit_s == 3.0
    assert b.options.mip_start_ewh_on is None and b.prev_plan is None and b.warnings == ()


def test_without_prices_the_problem_has_zero_prices_and_a_warning():
    b = built(request(8), price_day=None)
    np.testing.assert_array_equal(b.problem.price_eur_per_mwh, np.zeros(96))
    assert b.warnings == ("no prices stored for 2026-06-01: the solver was not run",)


def test_draw_forecasts_replace_the_profile_and_no_dr_ignores_the_grid():
    body = request(20).model_copy(
        update={
            "ewh_draw_forecasts": [s.DrawForecast(group_id="ewh-b", draw_kwh=[0.2] * 24)],
            "objective": "no_dr",
        }
    )
    cfg = feeder()
    p = built(body).problem
    np.testing.assert_array_equal(p.ewh_groups[1].draw_kwh, [0.2] * 24)
    np.testing.assert_array_equal(p.ewh_groups[0].draw_kwh, cfg.ewh_groups[0].draw_profile_kwh[120:])
    assert p.ignore_grid


def test_horizon_needs_a_full_hour_of_standard_time():
    assert horizon(dt.datetime(2026, 6, 1, 23, tzinfo=TZ), "Europe/Zurich") == (138, 6)
    with pytest.raises(InvalidInput) as err:
        horizon(dt.datetime(2026, 6, 1, 7, 30, tzinfo=TZ), "Europe/Zurich")
    assert [p for p, _ in err.value.issues] == ["#/interval_start"]


def test_check_request_reports_every_misfit_at_once():
    body = request(8)
    body.ewh_states[0].soc_kwh = 31.0  # above soc_max_kwh 30
    body.ewh_states.append(s.EwhState(group_id="nope", soc_kwh=1.0))
    body.pv_forecasts.pop()  # pv-g missing
    body.p_load_forecast_kw.append(1.0)  # past midnight
    cfg = feeder()
    with pytest.raises(InvalidInput) as err:
        check_request("f1", body, cfg, local(body), 96)
    assert err.value.detail == "4 field(s) do not fit feeder 'f1'"
    assert [p for p, _ in err.value.issues] == [
        "#/p_load_forecast_kw",
        "#/ewh_states/0/soc_kwh",
        "#/ewh_states/2/group_id",
        "#/pv_forecasts",
    ]


def _stored(start: dt.datetime, on: list[list[bool]], on_before_: list[bool], start_step: int) -> LastAnswer:
    """A last answer of configuration version 1 (its plan part, as parsed JSON)."""
    answer = {
        "plan": {
            "interval_period": {"start": start.isoformat()},
            "start_step": start_step,
            "n_steps": len(on[0]),
            "ewh": [{"on": row, "on_before": b} for row, b in zip(on, on_before_, strict=True)],
        }
    }
    return LastAnswer(answer, config_version=1)


def test_on_before_is_the_previous_plans_state_in_the_step_before():
    on = [[True, False, True], [False, False, True]]
    prev = _stored(at_hour(8), on, [True, False], 48)
    at = at_hour(8).astimezone(UTC)
    assert on_before(prev, at, 2) == [True, False]  # the plan's own step before
    assert on_before(prev, at + dt.timedelta(minutes=10), 2) == [True, False]  # step 0
    assert on_before(prev, at + dt.timedelta(minutes=30), 2) == [True, True]  # step 2
    assert on_before(prev, at + dt.timedelta(minutes=40), 2) == [False, False]  # past the plan
    assert on_before(prev, at, 3) == [False, False, False]  # other groups
    assert on_before(None, at, 2) == [False, False]


def test_previous_plan_only_of_the_same_configuration_and_day():
    prev = _stored(at_hour(8), [[True] * 96, [False] * 96], [False, False], 48)
    here = local(request(9))
    on, start_step = previous_plan(prev, 1, "Europe/Zurich", here)
    assert on.shape == (2, 96) and on.dtype == bool and start_step == 48
    assert previous_plan(prev, 2, "Europe/Zurich", here) is None
    assert previous_plan(prev, 1, "Europe/Zurich", here + dt.timedelta(days=1)) is None
    assert previous_plan(None, 1, "Europe/Zurich", here) is None


def test_mip_start_is_the_previous_plan_shifted_to_the_horizon():
    on = np.zeros((2, 96), dtype=bool)
    on[0, 6:12] = True
    start = mip_start((on, 48), 54, 2, 90)
    assert start is not None and start.shape == (2, 90) and start.dtype == float
    np.testing.assert_array_equal(start[0, :6], 1.0)
    assert mip_start((on, 48), 54, 3, 90) is None
    assert mip_start(None, 54, 2, 90) is None


def test_a_previous_plan_reaches_on_before_the_mip_start_and_the_fallback():
    on = [[k % 2 == 0 for k in range(96)], [True] * 96]
    prev = _stored(at_hour(8), on, [False, False], 48)
    b = built(request(9), last=prev)
    assert [g.on_before for g in b.problem.ewh_groups] == [False, True]  # step 5 of the plan
    assert b.prev_plan is not None and b.prev_plan[1] == 48
    assert b.options.mip_start_ewh_on is not None
    np.testing.assert_array_equal(b.options.mip_start_ewh_on, np.asarray(on, dtype=float)[:, 6:])
    assert built(request(9), last=prev, config_version=2).prev_plan is None
