"""api.convert.response: a schedule as the API's answer, and back through the stored JSON."""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math

import numpy as np

from api.convert.problem import LastAnswer, on_before, previous_plan
from api.convert.response import SHED_EPS_KW
from api.decision import Decision
from api.solver_runner import RunOutcome
from controller.fallback import safe_rule, schedule_costs
from controller.result import LimitViolation, SolveStatus
from tests.api.conftest import quick_solve
from tests.api.helpers import CREATED, answer, built, local, problem_of, request


def test_round_trip_through_the_stored_answer():
    body = request(8)
    problem = built(body).problem
    sch = safe_rule(problem)
    ans = answer(8)
    stored = LastAnswer(json.loads(ans.model_dump_json()), config_version=1)
    on, start_step = previous_plan(stored, 1, "Europe/Zurich", local(body))
    np.testing.assert_array_equal(on, sch.ewh_on)
    assert start_step == problem.start_step == 48
    later = body.interval_start.astimezone(dt.UTC) + dt.timedelta(hours=1)
    assert on_before(stored, later, 2) == [bool(x) for x in sch.ewh_on[:, 5]]
    plan = ans.plan
    assert plan.n_steps == 96 and plan.interval_period.duration == "PT16H"
    np.testing.assert_allclose([e.soc_kwh for e in plan.ewh], sch.soc_kwh, atol=1e-6)
    np.testing.assert_allclose(plan.p_transformer_kw, sch.p_transformer_kw, atol=1e-6)
    assert ans.commands.interval_period.duration == "PT1H"
    assert [c.on for c in ans.commands.ewh] == sch.ewh_on[:, :6].tolist()
    assert ans.control_request_id == plan.control_request_id == "rid" and ans.created_at == CREATED


def test_shed_pv_becomes_setpoints_of_ramp_groups_and_off_of_on_off_groups():
    problem = problem_of(12)
    sch = safe_rule(problem)
    fc = np.asarray([g.p_forecast_kw for g in problem.pv_groups], dtype=float)
    shed = np.zeros_like(fc)
    shed[:, 0] = fc[:, 0] / 2  # step 0: half shed
    shed[:, 1] = SHED_EPS_KW / 2  # step 1: below the curtailment threshold
    shed[:, 2] = fc[:, 2] + 5.0  # step 2: more than available, clipped
    sch = dataclasses.replace(sch, pv_shed_kw=shed)
    ans = answer(12, Decision(sch, "safe_rule", "not_run", ()))
    ramp, on_off = ans.commands.pv
    assert ramp.control == "ramp" and on_off.control == "on_off"
    assert ramp.setpoint_kw[:3] == [round(fc[0, 0] / 2, 6), None, 0.0] and ramp.off[:3] == [False] * 3
    assert on_off.setpoint_kw[:3] == [0.0, None, 0.0] and on_off.off[:3] == [True, False, True]
    assert ans.plan.pv[0].shed_kw[2] == round(fc[0, 2], 6)


def test_solver_answers_report_the_solvers_figures():
    problem = problem_of(8)
    result = dataclasses.replace(
        quick_solve(problem, None),
        status=SolveStatus.FEASIBLE,
        mip_gap=0.0123456789,
        slack_penalty_eur=math.nan,
        violations=(
            LimitViolation("soc_min_kwh", 1, 0.5, 1.25, (3, 4)),
            LimitViolation("p_max_kw", None, math.inf, 1.0, (1,)),
            LimitViolation("soc_terminal_min_kwh", 7, 0.1, 0.2, (0,)),
        ),
    )
    outcome = RunOutcome("ok", result, 3.5, 0.1234567891)
    decision = Decision(result.schedule, "incumbent", "feasible", ())
    d = answer(8, decision, outcome).diagnostics
    assert (d.status, d.decision_source, d.fallback_used) == ("feasible", "incumbent", False)
    assert (d.termination, d.route, d.mip_gap, d.slack_penalty_eur) == ("stub", "stub", 0.012346, None)
    assert (d.solve_time_s, d.solver_time_limit_s, d.deadline_s) == (0.123457, 3.5, 5.0)
    # the infinite violation is left out; a group index out of range names no group
    named = [(v.limit, v.group_id) for v in d.violations]
    assert named == [("soc_min_kwh", "ewh-b"), ("soc_terminal_min_kwh", None)]


def test_fallback_answers_report_the_schedules_costs():
    problem = problem_of(8)
    sch = safe_rule(problem)
    outcome = RunOutcome("timeout", None, 2.0, 2.1)
    d = answer(8, Decision(sch, "safe_rule", "timeout", ()), outcome).diagnostics
    costs = schedule_costs(problem, sch)
    assert d.objective_eur == round(costs["objective_eur"], 6) and d.slack_penalty_eur is None
    assert (d.status, d.termination, d.route, d.fallback_used, d.mip_gap) == (
        "timeout",
        "timeout",
        "safe_rule",
        True,
        None,
    )
    d = answer(8, Decision(sch, "previous_plan", "not_run", ())).diagnostics
    assert (d.solve_time_s, d.solver_time_limit_s, d.route) == (0.0, 0.0, "previous_plan")
