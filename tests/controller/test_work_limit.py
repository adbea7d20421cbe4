"""The work limit ``SolverOptions.mip_max_nodes``: honoured by every route, deterministic, validated.

The problem: three 1-h steps, five heaters of unequal power that must each heat one hour, two PV groups
switched off whole and a backflow limit that leaves the heaters a knapsack to fill every hour. HiGHS needs
branch-and-bound nodes beyond the root for it (every route, well under a second without a limit), so one
node binds: the answer is an incumbent (``feasible``), not the optimum, with a plan, and the same plan on
every run.
"""

from __future__ import annotations

import pytest

from controller.errors import ProblemValidationError
from controller.problem import ControlProblem, PvControl, SolverOptions
from controller.result import SolveStatus
from controller.solve import ROUTES, solve
from tests.controller.helpers import check_invariants, hourly

#: Rated powers of the five heaters [kW]; each needs one hour of heating (terminal SoC = its power x 1 h).
POWERS_KW = [8.19, 6.49, 5.99, 4.63, 4.88]


def knapsack_problem() -> ControlProblem:
    ewh = [dict(p=p, cap=2 * p, term=p) for p in POWERS_KW]
    pv = [([30.0] * 3, PvControl.ON_OFF), ([25.0] * 3, PvControl.ON_OFF)]
    return hourly([56.4, 37.6, 19.0], [0.0] * 3, ewh, pv=pv, p_min_kw=-8.59)


def _total_eur(r) -> float:
    return r.objective_eur + r.slack_penalty_eur


@pytest.fixture(scope="module")
def optimum_eur() -> float:
    r = solve(knapsack_problem(), SolverOptions(route="highs", time_limit_s=60.0))
    assert r.status == SolveStatus.OPTIMAL
    return _total_eur(r)


@pytest.mark.parametrize("route", ROUTES)
def test_one_node_binds_and_the_answer_is_the_incumbent(route: str, optimum_eur: float) -> None:
    p = knapsack_problem()
    r = solve(p, SolverOptions(route=route, mip_max_nodes=1, time_limit_s=60.0))
    assert r.status == SolveStatus.FEASIBLE
    assert r.has_solution and r.mip_gap > 0
    assert _total_eur(r) >= optimum_eur - 1e-9
    check_invariants(p, r)


@pytest.mark.parametrize("route", ROUTES)
def test_the_same_work_limit_gives_the_same_answer_twice(route: str) -> None:
    opts = SolverOptions(route=route, mip_max_nodes=1, time_limit_s=60.0)
    a, b = solve(knapsack_problem(), opts), solve(knapsack_problem(), opts)
    assert a.schedule is not None and b.schedule is not None
    assert (a.schedule.ewh_on == b.schedule.ewh_on).all()
    assert (a.schedule.pv_shed_kw == b.schedule.pv_shed_kw).all()
    assert (a.status, a.objective_eur, a.mip_gap) == (b.status, b.objective_eur, b.mip_gap)


@pytest.mark.parametrize("route", ROUTES)
def test_a_work_limit_that_does_not_bind_leaves_the_optimum(route: str, optimum_eur: float) -> None:
    r = solve(knapsack_problem(), SolverOptions(route=route, mip_max_nodes=100_000, time_limit_s=60.0))
    assert r.status == SolveStatus.OPTIMAL
    assert _total_eur(r) == pytest.approx(optimum_eur, rel=1e-4)  # within the default gap


@pytest.mark.parametrize("nodes", [0, -3, 2.5, True, "100"])
def test_a_bad_work_limit_is_refused(nodes: object) -> None:
    with pytest.raises(ProblemValidationError, match=r"options\.mip_max_nodes") as info:
        solve(knapsack_problem(), SolverOptions(mip_max_nodes=nodes))  # type: ignore[arg-type]
    assert "integer >= 1" in str(info.value)
