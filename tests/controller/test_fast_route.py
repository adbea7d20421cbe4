"""Control flow of the fast route at c_sw = 0: the compact MILP's answer is final when it has a plan."""

from __future__ import annotations

import dataclasses

import pytest

import controller.fast_route as fast_route
from controller.formulation import prepare
from controller.problem import SolverOptions
from controller.result import SolveStatus
from tests.controller.test_rounding_cuts import one_step_problem


def _compact_as(status: SolveStatus, calls: list[str]):
    """A stand-in for ``solve_model``: the real solve, its status replaced by ``status``."""
    real = fast_route.solve_model

    def fake(model, *args, **kwargs):
        calls.append("milp")
        res = real(model, *args, **kwargs)
        if status == SolveStatus.FEASIBLE:
            return dataclasses.replace(res, status=status, mip_gap=0.5)
        return dataclasses.replace(res, status=status, schedule=None, objective_eur=float("nan"))

    return fake


def test_a_compact_incumbent_is_returned_without_column_generation(monkeypatch: pytest.MonkeyPatch) -> None:
    # the solver stopped at its share of the limit with a plan: the rest of the limit is too short for column
    # generation and the state graph, so the incumbent is the answer (an overrun here missed the deadline)
    calls: list[str] = []
    monkeypatch.setattr(fast_route, "solve_model", _compact_as(SolveStatus.FEASIBLE, calls))
    monkeypatch.setattr(fast_route, "solve_colgen", lambda *a, **k: pytest.fail("column generation ran"))
    res = fast_route.solve_fast(prepare(one_step_problem(1.5)), SolverOptions(time_limit_s=5.0))
    assert calls == ["milp"]
    assert res.status == SolveStatus.FEASIBLE and res.has_solution
    assert res.termination.startswith("compact milp with rounding cuts")


def test_without_a_compact_plan_column_generation_takes_over(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    monkeypatch.setattr(fast_route, "solve_model", _compact_as(SolveStatus.NO_SOLUTION, calls))
    real_colgen = fast_route.solve_colgen

    def colgen(*args, **kwargs):
        calls.append("colgen")
        return real_colgen(*args, **kwargs)

    monkeypatch.setattr(fast_route, "solve_colgen", colgen)
    res = fast_route.solve_fast(prepare(one_step_problem(1.5)), SolverOptions(time_limit_s=5.0))
    assert calls[:2] == ["milp", "colgen"]
    assert res.has_solution
    assert res.objective_eur == pytest.approx(0.2)  # both heaters on (test_rounding_cuts' hand case)


def test_on_off_pv_groups_branch_by_pseudo_costs_from_the_first_node(monkeypatch: pytest.MonkeyPatch) -> None:
    # whole PV groups switched off make the compact MILP's primal side hard: it branches by pseudo-costs from
    # the first node (as with voltage rows), ramp-only problems without grid rows keep HiGHS's default
    from controller.problem import PvControl
    from tests.controller.helpers import hourly

    heaters = [dict(p=5.0, cap=5.0), dict(p=2.0, cap=4.0, on=True)]
    pv = [([10.0, 6.0, 0.0], PvControl.RAMP), ([4.0, 8.0, 0.0], PvControl.ON_OFF)]
    on_off = prepare(hourly([50.0, 10.0, 30.0], [1, 1, 1], heaters, pv=pv, p_min_kw=-5.0))
    ramp = prepare(hourly([50.0, 10.0, 30.0], [1, 1, 1], heaters, pv=pv[:1], p_min_kw=-5.0))
    assert fast_route.pseudo_cost_first(on_off)
    assert not fast_route.pseudo_cost_first(ramp)

    seen: list[object] = []
    real = fast_route.solve_model

    def spy(model, *args, **kwargs):
        seen.append(kwargs.get("highs_options"))
        return real(model, *args, **kwargs)

    monkeypatch.setattr(fast_route, "solve_model", spy)
    res = fast_route.solve_fast(on_off, SolverOptions(time_limit_s=5.0))
    assert res.status == SolveStatus.OPTIMAL
    assert seen == [fast_route.PSEUDO_COST_OPTIONS]  # the compact MILP ran, with the option
