"""The uncertainty-aware modes (``controller.uncertainty``): chance, robust and scenario planning."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from controller.errors import ProblemValidationError
from controller.formulation import prepare
from controller.problem import ControlProblem, PvControl, SolverOptions
from controller.scenario_route import candidate_problems, expected_cost_eur, scenario_problems
from controller.solve import solve
from controller.uncertainty import Uncertainty, UncertaintyMode
from tests.controller.helpers import hourly
from tests.controller.test_grid_rows_agree import random_problem

GAP = 1e-7


def sunny(load_kw: float = 0.0) -> ControlProblem:
    """Four 1-h steps: PV 6 kW forecast at steps 1-2, backflow limit -4 kW, two 2 kW heaters that
    heat cheaply at step 0 or expensively at steps 1-3, shedding 0.342 EUR/kWh."""
    p = hourly(
        price=[20.0, 150.0, 150.0, 150.0],
        load=[load_kw] * 4,
        ewh=[{"p": 2.0, "cap": 4.0, "term": 0.0}, {"p": 2.0, "cap": 4.0, "term": 0.0}],
        pv=[([0.0, 6.0, 6.0, 0.0], PvControl.RAMP)],
        p_min_kw=-4.0,
    )
    pv = dataclasses.replace(p.pv_groups[0], p_rated_kw=12.0)
    return dataclasses.replace(p, pv_groups=(pv,))


def with_u(p: ControlProblem, mode: str, scen: np.ndarray | None = None, upper=None, **kw) -> ControlProblem:
    u = Uncertainty(UncertaintyMode(mode), None if scen is None else np.asarray(scen, float), upper, **kw)
    return dataclasses.replace(p, uncertainty=u)


def total(r) -> float:
    return r.objective_eur + r.slack_penalty_eur


def point_scenarios(p: ControlProblem, k: int = 1) -> np.ndarray:
    return np.repeat(np.array([v.p_forecast_kw for v in p.pv_groups], dtype=float)[None], k, axis=0)


@pytest.mark.parametrize("mode", ["chance", "robust", "scenario"])
@pytest.mark.parametrize("seed", range(6))
def test_no_spread_gives_the_deterministic_optimum(mode: str, seed: int) -> None:
    """Scenarios and an upper bound equal to the point forecast: every mode is the deterministic one."""
    p = random_problem(seed)
    if not p.pv_groups:
        return
    det = solve(p, SolverOptions(mip_rel_gap=GAP))
    point = point_scenarios(p, 3)
    q = with_u(p, mode, point, point[0])
    got = solve(q, SolverOptions(mip_rel_gap=GAP))
    assert total(got) == pytest.approx(total(det), rel=1e-6, abs=1e-6)


def test_robust_holds_eq1_at_the_upper_bound() -> None:
    """With PV up to 9 kW the limit -4 kW needs both heaters on at the PV steps (or shedding): the robust
    plan's transformer power at the bound stays within p_min, the deterministic one does not."""
    p = sunny()
    upper = np.array([[0.0, 9.0, 9.0, 0.0]])
    det = solve(p, SolverOptions(mip_rel_gap=GAP))
    rob = solve(with_u(p, "robust", upper=upper), SolverOptions(mip_rel_gap=GAP))
    for res, ok in ((det, False), (rob, True)):
        assert res.schedule is not None
        e = 2.0 * res.schedule.ewh_on.sum(axis=0)
        p_tr_at_bound = 0.0 - upper[0] + res.schedule.pv_shed_kw.sum(axis=0) + e
        assert bool((p_tr_at_bound >= -4.0 - 1e-6).all()) is ok
    assert rob.objective_eur >= det.objective_eur - 1e-9  # caution costs


def test_chance_plans_against_the_quantile() -> None:
    """Four scenarios 6 / 7 / 8 / 9 kW: level 0.5 plans against 7.5 kW, level 1 against 9 kW (robust)."""
    p = sunny()
    scen = np.array([[[0.0, x, x, 0.0]] for x in (6.0, 7.0, 8.0, 9.0)])
    from controller.quantile_plan import with_planning_curve

    q = with_planning_curve(with_u(p, "chance", scen, level=0.5))
    assert np.allclose(q.pv_groups[0].p_peak_kw, [0.0, 7.5, 7.5, 0.0])
    assert np.allclose(q.pv_groups[0].p_forecast_kw, p.pv_groups[0].p_forecast_kw)  # energy terms unchanged
    top = solve(with_u(p, "chance", scen, level=1.0), SolverOptions(mip_rel_gap=GAP))
    rob = solve(with_u(p, "robust", upper=scen[-1]), SolverOptions(mip_rel_gap=GAP))
    assert total(top) == pytest.approx(total(rob), rel=1e-9)


def test_a_curve_below_the_forecast_never_relaxes_the_plan() -> None:
    p = sunny()
    low = np.array([[[0.0, 1.0, 1.0, 0.0]]])
    det = solve(p, SolverOptions(mip_rel_gap=GAP))
    got = solve(with_u(p, "chance", low, level=0.5), SolverOptions(mip_rel_gap=GAP))
    assert total(got) == pytest.approx(total(det), rel=1e-9)


def _brute_force_expected(p: ControlProblem, scen: np.ndarray) -> tuple[float, np.ndarray]:
    """The lowest expected cost over every heater plan of ``p`` (shed per scenario), and its plan."""
    pps = [prepare(q) for q in scenario_problems(with_u(p, "scenario", scen))]
    g, n = len(p.ewh_groups), p.n_steps
    best = (np.inf, np.zeros((g, n)))
    for bits in itertools.product((0.0, 1.0), repeat=g * n):
        on = np.asarray(bits).reshape(g, n)
        c = expected_cost_eur(pps, on, SolverOptions())
        if c < best[0]:
            best = (c, on)
    return best


def test_scenario_mode_never_costs_more_in_expectation_than_the_point_plan() -> None:
    """The chosen plan's expected cost is the least among the candidates (the point plan is one), and
    within the exhaustive optimum's reach on a problem small enough to enumerate."""
    p = sunny()
    scen = np.array([[[0.0, x, x, 0.0]] for x in (3.0, 6.0, 9.0, 10.0)])
    q = with_u(p, "scenario", scen)
    pps = [prepare(x) for x in scenario_problems(q)]
    got = solve(q, SolverOptions(mip_rel_gap=GAP))
    assert got.schedule is not None and got.route.startswith("scenario/")
    chosen = expected_cost_eur(pps, got.schedule.ewh_on, SolverOptions())
    for cand in candidate_problems(q):
        r = solve(cand, SolverOptions(mip_rel_gap=GAP))
        assert chosen <= expected_cost_eur(pps, r.schedule.ewh_on, SolverOptions()) + 1e-9
    best, _ = _brute_force_expected(p, scen)
    assert best <= chosen + 1e-9
    det = solve(p, SolverOptions(mip_rel_gap=GAP))
    assert chosen <= expected_cost_eur(pps, det.schedule.ewh_on, SolverOptions()) + 1e-9


def test_two_stage_shares_the_first_steps_and_matches_enumeration() -> None:
    """``recourse="full"``: the stacked MILP's expected cost equals the enumeration over the shared
    first step's heater states, each scenario's remainder solved on its own."""
    p = sunny()
    scen = np.array([[[0.0, x, x, 0.0]] for x in (3.0, 9.0)])
    q = with_u(p, "scenario", scen, recourse="full", shared_steps=1)
    got = solve(q, SolverOptions(mip_rel_gap=GAP))
    assert got.status.value == "optimal" and got.route == "scenario"
    best = np.inf
    for first in itertools.product((False, True), repeat=2):  # the shared step-0 heater states
        costs = []
        for sp in scenario_problems(q):
            pps = prepare(sp)
            c_best = np.inf
            for rest in itertools.product((0.0, 1.0), repeat=2 * 3):
                on = np.concatenate(
                    [np.asarray(first, float)[:, None], np.asarray(rest).reshape(2, 3)], axis=1
                )
                c_best = min(c_best, expected_cost_eur([pps], on, SolverOptions()))
            costs.append(c_best)
        best = min(best, float(np.mean(costs)))
    assert total(got) == pytest.approx(best, rel=1e-6)


@pytest.mark.parametrize(
    ("mode", "field"),
    [
        ("scenario", "uncertainty.scenarios_kw"),
        ("chance", "uncertainty.scenarios_kw"),
        ("robust", "uncertainty.upper_kw"),
    ],
)
def test_a_mode_without_its_series_is_an_error_naming_it(mode: str, field: str) -> None:
    with pytest.raises(ProblemValidationError) as exc:
        solve(with_u(sunny(), mode))
    assert field in str(exc.value)


def test_bad_shapes_and_levels_are_named() -> None:
    p = sunny()
    with pytest.raises(ProblemValidationError) as exc:
        solve(with_u(p, "chance", np.zeros((2, 1, 3)), level=0.3))
    text = str(exc.value)
    assert "uncertainty.scenarios_kw" in text and "uncertainty.level" in text


def test_deterministic_and_no_dr_ignore_the_spread() -> None:
    p = sunny()
    scen = np.array([[[0.0, 9.0, 9.0, 0.0]]])
    det = solve(p, SolverOptions(mip_rel_gap=GAP))
    assert total(solve(with_u(p, "deterministic", scen), SolverOptions(mip_rel_gap=GAP))) == pytest.approx(
        total(det)
    )
    nodr = dataclasses.replace(p, ignore_grid=True)
    assert total(solve(with_u(nodr, "robust", upper=scen[0]))) == pytest.approx(total(solve(nodr)))


def test_the_scenario_answer_sheds_what_the_point_forecast_needs_for_its_heaters() -> None:
    """Whichever candidate is chosen, the answer's shed is the point forecast's for the chosen heaters:
    the planned transformer power holds p_min wherever shedding can hold it, and no more is shed."""
    p = sunny()
    scen = np.array([[[0.0, x, x, 0.0]] for x in (8.0, 9.0, 10.0, 10.0)])  # the quantile plans win
    got = solve(with_u(p, "scenario", scen), SolverOptions(mip_rel_gap=GAP))
    assert "candidate 0 " not in got.termination  # a quantile candidate was chosen
    sch = got.schedule
    e = 2.0 * sch.ewh_on.sum(axis=0)
    p_tr = 0.0 - np.asarray(p.pv_groups[0].p_forecast_kw) + sch.pv_shed_kw.sum(axis=0) + e
    assert np.allclose(sch.p_transformer_kw, p_tr)
    assert (p_tr >= p.p_min_kw - 1e-9).all()
    assert np.allclose(
        sch.pv_shed_kw.sum(axis=0), np.maximum(p.p_min_kw - (e - p.pv_groups[0].p_forecast_kw), 0.0)
    )
