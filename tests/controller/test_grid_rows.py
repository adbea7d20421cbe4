"""Grid limit rows (feeder heads, node voltages): hand-solved cases through every route, soft rows,
validation, and the model without rows unchanged."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from controller.errors import ProblemValidationError
from controller.fallback import grid_row_violations, safe_rule
from controller.formulation import prepare
from controller.milp_model import build
from controller.modes import Mode, ModePolicy
from controller.problem import GridLimitRow, PvControl, SolverOptions
from controller.result import SolveStatus
from controller.solve import solve
from tests.controller import baseline_models
from tests.controller.helpers import check_grid_rows, check_invariants, hourly

ROUTES = ["fast", "highs", "pyomo"]


def two_heaters(price: list[float], pv: list[float] | None = None):
    """Two 2 kW groups that each need exactly one 1-h on-step (2 kWh by midnight, 2 kWh tank)."""
    heater = dict(p=2.0, cap=2.0, term=2.0)
    pvs = None if pv is None else [(pv, PvControl.RAMP)]
    return hourly(price, [0.0] * len(price), [heater, dict(heater)], pv=pvs)


@pytest.mark.parametrize("route", ROUTES)
def test_feeder_heads_move_the_heaters(route: str) -> None:
    # group 0 on feeder 1 (load 3 kW in step 0, head limit 4 kW): heating in step 0 would give 5 kW;
    # group 1 and the PV (5 kW in step 1) on feeder 2, backflow limit -3 kW: in step 1 either group 1 heats
    # (+2 kW -> -3 kW) or 2 kW are shed (0.684 EUR). Step 0 is cheaper (10 vs 50 EUR/MWh), so without the
    # rows both heat in step 0 (0.04 EUR); with them both heat in step 1: 2 x 2 kWh x 0.05 = 0.20 EUR.
    p = two_heaters([10.0, 50.0], pv=[0.0, 5.0])
    free = solve(p, SolverOptions(route=route))
    assert free.objective_eur == pytest.approx(0.04, abs=1e-9)
    rows = (
        GridLimitRow("feeder 1 head", np.array([3.0, 0.0]), np.array([1.0, 0.0]), np.array([0.0]), upper=4.0),
        GridLimitRow("feeder 2 head", np.zeros(2), np.array([0.0, 1.0]), np.array([-1.0]), lower=-3.0),
    )
    r = solve(dataclasses.replace(p, grid_rows=rows), SolverOptions(route=route))
    assert r.status == SolveStatus.OPTIMAL
    assert r.objective_eur == pytest.approx(0.20, abs=1e-9)
    assert r.schedule is not None and r.schedule.ewh_on.tolist() == [[False, True], [False, True]]
    assert r.violations == ()
    assert r.grid_row_values is not None
    np.testing.assert_allclose(r.grid_row_values, [[3.0, 2.0], [0.0, -3.0]], atol=1e-9)
    check_invariants(p, r)
    check_grid_rows(dataclasses.replace(p, grid_rows=rows), r)


@pytest.mark.parametrize("route", ROUTES)
def test_voltage_row_prefers_the_far_heater(route: str) -> None:
    # 10 kW PV in step 0 raises the voltage by 0.004 p.u./kW = 0.040 p.u.; the limit is 0.030 p.u.
    # A heater on lowers it by 0.001 (near bus) or 0.005 (far bus) p.u./kW, i.e. 0.002 / 0.010 p.u. at 2 kW;
    # shedding lowers it by 0.004 p.u./kW at 0.342 EUR/kWh. Cheapest: the far heater heats in step 0
    # (50 EUR/MWh), the near one in step 1 (10 EUR/MWh): 0.10 + 0.02 = 0.12 EUR, nothing shed.
    p = two_heaters([50.0, 10.0], pv=[10.0, 0.0])
    row = GridLimitRow(
        "bus 20 voltage", np.zeros(2), np.array([-0.001, -0.005]), np.array([0.004]), upper=0.030
    )
    q = dataclasses.replace(p, grid_rows=(row,))
    r = solve(q, SolverOptions(route=route))
    assert r.status == SolveStatus.OPTIMAL
    assert r.objective_eur == pytest.approx(0.12, abs=1e-9)
    assert r.shed_cost_eur == pytest.approx(0.0, abs=1e-9)
    assert r.schedule is not None and r.schedule.ewh_on.tolist() == [[False, True], [True, False]]
    np.testing.assert_allclose(r.grid_row_values, [[0.030, -0.002]], atol=1e-9)
    check_invariants(q, r)
    check_grid_rows(q, r)


@pytest.mark.parametrize("route", ROUTES)
def test_voltage_row_sheds_when_heaters_cannot_help(route: str) -> None:
    # one near heater only: it lowers the rise by 0.002 p.u. in step 0 (0.08 EUR more than step 1), which
    # leaves 0.008 p.u. = 2 kW to shed (0.684 EUR); without it 2.5 kW are shed (0.855 EUR).
    # Optimum: heater in step 0 (0.10 EUR) + 2 kW shed (0.684 EUR) = 0.784 EUR.
    p = hourly([50.0, 10.0], [0.0, 0.0], [dict(p=2.0, cap=2.0, term=2.0)], pv=[([10.0, 0.0], PvControl.RAMP)])
    row = GridLimitRow("bus 5 voltage", np.zeros(2), np.array([-0.001]), np.array([0.004]), upper=0.030)
    q = dataclasses.replace(p, grid_rows=(row,))
    r = solve(q, SolverOptions(route=route))
    assert r.objective_eur == pytest.approx(0.10 + 0.342 * 2.0, abs=1e-9)
    assert r.schedule is not None and r.schedule.pv_shed_kw[0, 0] == pytest.approx(2.0, abs=1e-9)
    check_grid_rows(q, r)


@pytest.mark.parametrize("route", ROUTES)
def test_soft_row_broken_is_reported_and_penalised(route: str) -> None:
    # a head limit of 1 kW under a constant 3 kW load: 2 kW over in both steps whatever the plan
    p = two_heaters([10.0, 50.0])
    row = GridLimitRow(
        "feeder 1 head", np.array([3.0, 3.0]), np.array([1.0, 0.0]), np.zeros(0), upper=1.0,
        penalty_eur_per_unit_h=7.0,
    )  # fmt: skip
    q = dataclasses.replace(p, grid_rows=(row,))
    r = solve(q, SolverOptions(route=route))
    assert r.status == SolveStatus.OPTIMAL
    # group 0 heats in the step it makes worst least: either step adds 2 kW over, so the cheaper one
    assert r.objective_eur == pytest.approx(0.04, abs=1e-9)
    assert r.slack_penalty_eur == pytest.approx(7.0 * (2.0 + 4.0), abs=1e-9)
    (v,) = r.violations
    assert (v.limit, v.row, v.group, v.steps) == ("grid_row_upper", 0, None, (0, 1))
    assert v.max_violation == pytest.approx(4.0) and v.total == pytest.approx(6.0)
    check_grid_rows(q, r)


@pytest.mark.parametrize("route", ROUTES)
def test_hard_row_that_cannot_hold_is_infeasible(route: str) -> None:
    p = two_heaters([10.0, 50.0])
    row = GridLimitRow("feeder 1 head", np.array([3.0, 3.0]), np.zeros(2), np.zeros(0), upper=1.0, soft=False)
    r = solve(dataclasses.replace(p, grid_rows=(row,)), SolverOptions(route=route))
    assert r.status == SolveStatus.INFEASIBLE
    assert r.schedule is None and r.grid_row_values is None


def test_no_dr_ignores_rows() -> None:
    p = dataclasses.replace(two_heaters([10.0, 50.0]), ignore_grid=True)
    row = GridLimitRow("feeder 1 head", np.array([3.0, 3.0]), np.ones(2), np.zeros(0), upper=1.0, soft=False)
    for route in ROUTES:
        r = solve(dataclasses.replace(p, grid_rows=(row,)), SolverOptions(route=route))
        assert r.status == SolveStatus.OPTIMAL and r.objective_eur == pytest.approx(0.04, abs=1e-9)
        assert r.grid_row_values is not None and r.grid_row_values.shape == (0, 2)


def test_rows_are_appended_to_the_model_without_rows() -> None:
    # the columns and rows of the model without grid rows come first, unchanged, in the model with rows
    p = two_heaters([10.0, 50.0], pv=[0.0, 5.0])
    row = GridLimitRow("feeder 2 head", np.zeros(2), np.array([0.0, 1.0]), np.array([-1.0]), lower=-3.0)
    a = build(prepare(p)).lp
    b = build(prepare(dataclasses.replace(p, grid_rows=(row,)))).lp
    nc, nr = a.cost.size, a.row_lower.size
    assert b.cost.size == nc + 2 and b.row_lower.size == nr + 2
    np.testing.assert_array_equal(b.cost[:nc], a.cost)
    np.testing.assert_array_equal(b.col_lower[:nc], a.col_lower)
    np.testing.assert_array_equal(b.col_upper[:nc], a.col_upper)
    np.testing.assert_array_equal(b.row_lower[:nr], a.row_lower)
    np.testing.assert_array_equal(b.row_upper[:nr], a.row_upper)
    assert (b.a[:nr, :nc] != a.a).nnz == 0 and b.a[:nr, nc:].nnz == 0


def test_validation_names_every_issue() -> None:
    p = two_heaters([10.0, 50.0], pv=[0.0, 5.0])
    bad = (
        GridLimitRow("", np.array([1.0, np.nan]), np.ones(3), np.ones(1), lower=2.0, upper=1.0),
        GridLimitRow("b", np.zeros(5), np.ones(2), np.ones(2), upper=-math.inf, penalty_eur_per_unit_h=-1.0),
        GridLimitRow("c", np.zeros(2), np.array([1.0, math.inf]), np.ones(1), lower=math.nan),
    )
    with pytest.raises(ProblemValidationError) as e:
        solve(dataclasses.replace(p, grid_rows=bad))
    assert {i.field for i in e.value.issues} == {
        "grid_rows[0].name",
        "grid_rows[0].constant",
        "grid_rows[0].coef_ewh_per_kw",
        "grid_rows[0].lower",
        "grid_rows[1].constant",
        "grid_rows[1].coef_pv_per_kw",
        "grid_rows[1].upper",
        "grid_rows[1].penalty_eur_per_unit_h",
        "grid_rows[2].coef_ewh_per_kw",
        "grid_rows[2].lower",
    }


def test_fallback_reports_the_rows_it_does_not_enforce() -> None:
    # the safe rule steers by the transformer only: both empty 2 kWh tanks must heat in both steps (2 kWh
    # drawn in step 1, 2 kWh needed at midnight), 4 kW on a 2 kW feeder head; it reports the break as the
    # solver would
    p = hourly([10.0, 50.0], [0.0, 0.0], [dict(p=2.0, cap=2.0, term=2.0, draw=[0.0, 2.0])] * 2)
    row = GridLimitRow("feeder head", np.zeros(2), np.ones(2), np.zeros(0), upper=2.0)
    q = dataclasses.replace(p, grid_rows=(row,))
    sch = safe_rule(q)
    assert sch.ewh_on.all()
    np.testing.assert_allclose(sch.grid_row_values, [[4.0, 4.0]])
    (v,) = grid_row_violations(q, sch)
    assert (v.limit, v.row, v.steps) == ("grid_row_upper", 0, (0, 1))
    assert v.max_violation == pytest.approx(2.0) and v.total == pytest.approx(4.0)


def test_problem_at_cuts_the_row_constants() -> None:
    p = hourly([10.0] * 24, [0.0] * 24, [dict(p=2.0, cap=4.0)])
    row = GridLimitRow("head", np.arange(24.0), np.ones(1), np.zeros(0), upper=30.0)
    cut = ModePolicy(Mode.MPC, dt_min=60.0).problem_at(dataclasses.replace(p, grid_rows=(row,)), 20)
    np.testing.assert_array_equal(cut.grid_rows[0].constant, [20.0, 21.0, 22.0, 23.0])


def test_models_without_rows_are_bit_identical_to_the_golden_digests() -> None:
    # data/models_without_rows.json holds the digests of the three model forms as built by the controller
    # before grid rows existed (tests/controller/baseline_models.py, recomputable by any version)
    golden = json.loads((Path(__file__).parent / "data" / "models_without_rows.json").read_text())
    assert len(golden) == baseline_models.N_PROBLEMS
    for seed, want in golden.items():
        assert baseline_models.digests(baseline_models.problem(int(seed))) == want, seed
