"""api.decision: every branch of the choice between the solver's schedule and the fallbacks."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
import pytest

from api import schemas as s
from api.decision import FALLBACK_SOURCES, answer_status, decide, fallback_warning, usable
from api.solver_runner import RunOutcome
from controller.fallback import previous_plan_remainder, safe_rule
from controller.result import SolveStatus
from tests.api.conftest import quick_solve
from tests.api.helpers import problem_of


@pytest.fixture
def problem():
    return problem_of(9)


def _ok(problem, **changes):
    return RunOutcome("ok", dataclasses.replace(quick_solve(problem, None), **changes), 3.0, 0.5)


def _prev_plan(problem):
    """A plan of the hour before that covers this horizon: heaters on in every other step."""
    on = np.zeros((len(problem.ewh_groups), problem.n_steps + 6), dtype=bool)
    on[:, ::2] = True
    return on, problem.start_step - 6


def test_an_optimal_schedule_is_used(problem):
    outcome = _ok(problem)
    d = decide(problem, outcome, _prev_plan(problem))
    assert (d.source, d.status, d.warnings) == ("optimal", "optimal", ())
    assert d.schedule is outcome.result.schedule


def test_a_feasible_schedule_is_the_incumbent(problem):
    d = decide(problem, _ok(problem, status=SolveStatus.FEASIBLE), None)
    assert (d.source, d.status, d.warnings) == ("incumbent", "feasible", ())


def test_without_a_schedule_the_previous_plan_follows(problem):
    prev = _prev_plan(problem)
    d = decide(problem, _ok(problem, status=SolveStatus.NO_SOLUTION, schedule=None), prev)
    assert (d.source, d.status) == ("previous_plan", "no_solution")
    assert d.warnings == ("solver returned no_solution without a usable schedule",)
    np.testing.assert_array_equal(d.schedule.ewh_on, previous_plan_remainder(problem, *prev).ewh_on)


def test_an_unusable_schedule_falls_back_to_the_safe_rule(problem):
    sch = quick_solve(problem, None).schedule
    bad = dataclasses.replace(sch, p_transformer_kw=sch.p_transformer_kw * np.nan)
    d = decide(problem, _ok(problem, schedule=bad), None)
    assert (d.source, d.status) == ("safe_rule", "optimal")
    assert d.warnings == ("solver returned optimal without a usable schedule",)
    np.testing.assert_array_equal(d.schedule.ewh_on, safe_rule(problem).ewh_on)


def test_a_previous_plan_that_does_not_cover_the_horizon_gives_the_safe_rule(problem):
    on, start_step = _prev_plan(problem)
    d = decide(problem, RunOutcome("timeout", None, 1.5, 1.6), (on[:, :-1], start_step))
    assert (d.source, d.status) == ("safe_rule", "timeout")
    assert d.warnings == ("solver gave no answer within 1.5 s",)


@pytest.mark.parametrize(
    ("outcome", "status", "warning"),
    [
        (None, "not_run", None),
        (RunOutcome("skipped", None, 0.0, 0.0), "not_run", "no time left for the solver within the deadline"),
        (RunOutcome("timeout", None, 0.25, 0.3), "timeout", "solver gave no answer within 0.25 s"),
        (RunOutcome("error", None, 1.0, 0.1, "boom"), "error", "solver failed: boom"),
        (RunOutcome("error", None, 1.0, 0.1), "error", "solver failed: unknown error"),
        (RunOutcome("ok", None, 1.0, 0.1), "error", None),
    ],
)
def test_runs_without_a_result(problem, outcome, status, warning):
    assert answer_status(outcome) == status and fallback_warning(outcome) == warning
    d = decide(problem, outcome, _prev_plan(problem))
    assert d.source == "previous_plan" and d.warnings == ((warning,) if warning else ())


def test_usable_checks_every_shape_and_finite_values(problem):
    sch = quick_solve(problem, None).schedule
    assert usable(problem, sch)
    assert not usable(problem, dataclasses.replace(sch, ewh_on=sch.ewh_on[:1]))
    assert not usable(problem, dataclasses.replace(sch, soc_kwh=sch.soc_kwh[:, :-1]))
    assert not usable(problem, dataclasses.replace(sch, pv_shed_kw=np.full_like(sch.pv_shed_kw, np.inf)))
    assert not usable(problem, dataclasses.replace(sch, p_transformer_kw=None))


def test_every_solve_status_is_an_answer_status(problem):
    for st in SolveStatus:
        assert answer_status(_ok(problem, status=st)) == st.value
    assert set(typing.get_args(s.DiagnosticsStatus)) >= {st.value for st in SolveStatus}
    assert FALLBACK_SOURCES < set(typing.get_args(s.DecisionSource))
