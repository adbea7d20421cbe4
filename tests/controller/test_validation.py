"""Clear errors for bad input: every issue is reported at once, by field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.errors import ProblemValidationError
from controller.problem import EwhGroup, SolverOptions
from controller.solve import solve
from tests.controller.helpers import hourly

PRICE = [50.0, 10.0, 30.0]


def base():
    return hourly(PRICE, [0, 0, 0], [dict(p=1.0, cap=10.0, term=1.0)])


def fields(exc: pytest.ExceptionInfo[ProblemValidationError]) -> set[str]:
    return {i.field for i in exc.value.issues}


def test_wrong_shape() -> None:
    p = dataclasses.replace(base(), p_load_kw=np.zeros(5))
    with pytest.raises(ProblemValidationError) as e:
        solve(p)
    assert "p_load_kw" in fields(e)


def test_nan() -> None:
    p = dataclasses.replace(base(), price_eur_per_mwh=np.array([1.0, np.nan, 2.0]))
    with pytest.raises(ProblemValidationError, match="NaN"):
        solve(p)


def test_negative_capacity_and_power() -> None:
    g = EwhGroup(p_rated_kw=-1.0, soc_kwh=0.0, soc_max_kwh=-5.0, draw_kwh=np.zeros(3))
    p = dataclasses.replace(base(), ewh_groups=(g,))
    with pytest.raises(ProblemValidationError) as e:
        solve(p)
    assert {"ewh_groups[0].p_rated_kw", "ewh_groups[0].soc_max_kwh"} <= fields(e)


def test_horizon_past_midnight() -> None:
    p = dataclasses.replace(base(), start_step=22)  # 3 steps from 22:00 would end at 01:00
    with pytest.raises(ProblemValidationError, match="midnight"):
        solve(p)


def test_p_min_not_below_p_max() -> None:
    p = dataclasses.replace(base(), p_min_kw=10.0, p_max_kw=10.0)
    with pytest.raises(ProblemValidationError) as e:
        solve(p)
    assert "p_min_kw" in fields(e)


def test_several_issues_reported_together() -> None:
    p = dataclasses.replace(base(), p_load_kw=np.zeros(2), c_sw_eur=-1.0)
    with pytest.raises(ProblemValidationError) as e:
        solve(p)
    assert {"p_load_kw", "c_sw_eur"} <= fields(e)


def test_bad_options() -> None:
    with pytest.raises(ProblemValidationError) as e:
        solve(base(), SolverOptions(route="cplex", time_limit_s=0.0, mip_start_ewh_on=np.zeros((2, 3))))
    assert {"options.route", "options.time_limit_s", "options.mip_start_ewh_on"} <= fields(e)


def test_array_checks_name_each_bad_field_and_allow_negative_prices() -> None:
    from controller.problem import validate_problem

    ok = dataclasses.replace(base(), price_eur_per_mwh=np.array([-20.0, 10.0, 30.0]))
    assert validate_problem(ok) == []  # negative spot prices are real
    g0 = base().ewh_groups[0]
    bad = dataclasses.replace(
        ok,
        ewh_groups=(g0, dataclasses.replace(g0, draw_kwh=np.array([0.1, -0.2, 0.0]))),
        p_load_kw=np.array([1.0, np.inf, 0.0]),
    )
    issues = {i.field: i.problem for i in validate_problem(bad)}
    assert set(issues) == {"ewh_groups[1].draw_kwh", "p_load_kw"}
    assert "min is -0.2" in issues["ewh_groups[1].draw_kwh"] and "infinite" in issues["p_load_kw"]
