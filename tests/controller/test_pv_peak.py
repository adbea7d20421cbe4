"""Eq. (1) and the grid rows planned against the step's PV peak (``PvGroup.p_peak_kw``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.errors import ProblemValidationError
from controller.fallback import grid_row_violations, safe_rule
from controller.formulation import prepare
from controller.groups import make_pv_groups
from controller.modes import Mode, ModePolicy
from controller.problem import ControlProblem, PvControl, PvGroup, SolverOptions, assert_valid_problem
from controller.pv_peak import row_spike_shift, transformer_spike_kw
from controller.result import SolveStatus
from controller.solve import solve
from tests.controller.helpers import check_invariants, hourly
from tests.controller.test_grid_rows_agree import random_problem

GAP = 1e-6
ROUTES = ("fast", "highs", "pyomo")


def with_peak(p: ControlProblem, peaks: list[np.ndarray | None]) -> ControlProblem:
    pv = tuple(dataclasses.replace(v, p_peak_kw=pk) for v, pk in zip(p.pv_groups, peaks, strict=True))
    return dataclasses.replace(p, pv_groups=pv)


def spiky(p: ControlProblem, seed: int) -> ControlProblem:
    """``p`` with a random peak per group and step, between the mean and the rating (some groups none)."""
    rng = np.random.default_rng(seed + 10_000)
    peaks: list[np.ndarray | None] = []
    for v in p.pv_groups:
        mean = np.asarray(v.p_forecast_kw, dtype=float)
        spike = rng.uniform(0.0, 0.6, mean.size) * v.p_rated_kw * (mean > 0)
        peaks.append(None if rng.random() < 0.2 else np.minimum(mean + spike, max(v.p_rated_kw, 0.0)))
    return with_peak(p, peaks)


def two_steps(peak: list[float] | None) -> ControlProblem:
    """Two 1-h steps, no load, 4 kW PV mean, backflow limit -5 kW: the mean holds eq. (1), a 7 kW peak
    does not. Heating costs 0.04 EUR/kWh at step 0 and 0.5 EUR/kWh at step 1, shedding 0.342 EUR/kWh."""
    p = hourly(
        price=[40.0, 500.0],
        load=[0.0, 0.0],
        ewh=[{"p": 2.0, "cap": 10.0}],
        pv=[([4.0, 4.0], PvControl.RAMP)],
        p_min_kw=-5.0,
    )
    pv = dataclasses.replace(
        p.pv_groups[0], p_rated_kw=8.0, p_peak_kw=None if peak is None else np.asarray(peak, dtype=float)
    )
    return dataclasses.replace(p, pv_groups=(pv,))


@pytest.mark.parametrize("route", ROUTES)
def test_peak_breaks_eq1_where_the_mean_does_not(route: str) -> None:
    mean_only = solve(two_steps(None), SolverOptions(route=route))
    assert mean_only.status == SolveStatus.OPTIMAL
    assert not mean_only.schedule.ewh_on.any()
    assert np.allclose(mean_only.schedule.pv_shed_kw, 0.0)

    r = solve(two_steps([7.0, 7.0]), SolverOptions(route=route))
    assert r.status == SolveStatus.OPTIMAL
    assert not r.violations
    # step 0: heating (0.16 EUR) is cheaper than shedding 2 kW (0.684 EUR); step 1: shedding is cheaper
    assert r.schedule.ewh_on[0].tolist() == [True, False]
    assert r.schedule.pv_shed_kw[0] == pytest.approx([0.0, 2.0], abs=1e-6)
    # planned at the peak: the transformer power reported is the one at the peak, at the limit
    assert r.schedule.p_transformer_kw == pytest.approx([-5.0, -5.0], abs=1e-6)
    # the energy terms keep the mean: 2 kWh shed at 0.342 EUR/kWh, 2 kWh heated at 40 EUR/MWh
    assert r.shed_cost_eur == pytest.approx(0.684, abs=1e-6)
    assert r.spot_cost_eur == pytest.approx(0.08, abs=1e-6)


def test_peak_equal_to_mean_changes_nothing() -> None:
    for seed in range(10):
        p = random_problem(seed)
        same = with_peak(p, [np.asarray(v.p_forecast_kw, dtype=float) for v in p.pv_groups])
        a = solve(p, SolverOptions(route="fast", mip_rel_gap=GAP))
        b = solve(same, SolverOptions(route="fast", mip_rel_gap=GAP))
        assert a.status == b.status
        if a.schedule is not None:
            assert np.array_equal(a.schedule.ewh_on, b.schedule.ewh_on)
            assert np.array_equal(a.schedule.p_transformer_kw, b.schedule.p_transformer_kw)
            assert np.array_equal(a.schedule.grid_row_values, b.schedule.grid_row_values)


def peak_holds(p: ControlProblem, r) -> None:
    """Recomputed here: eq. (1) at every group's peak, and each row's side that the peak pushes toward,
    hold unless reported broken (the screen of :mod:`controller.pv_peak` must not drop a binding step)."""
    sch = r.schedule
    broken = {(v.limit, v.row) for v in r.violations}
    peak = np.array(
        [
            np.asarray(v.p_forecast_kw if v.p_peak_kw is None else v.p_peak_kw, dtype=float)
            for v in p.pv_groups
        ]
    ).reshape(len(p.pv_groups), p.n_steps)
    mean = np.array([np.asarray(v.p_forecast_kw, dtype=float) for v in p.pv_groups]).reshape(peak.shape)
    e_on = sum(e.p_rated_kw * sch.ewh_on[g] for g, e in enumerate(p.ewh_groups))
    p_tr_peak = np.asarray(p.p_load_kw) + e_on - (peak - sch.pv_shed_kw).sum(axis=0)
    if ("p_min_kw", None) not in broken:
        assert np.all(p_tr_peak >= p.p_min_kw - 1e-5)
    for i, row in enumerate(p.grid_rows):
        v_mean = np.array(row.constant, dtype=float)
        v_mean = v_mean + sum(
            row.coef_ewh_per_kw[g] * e.p_rated_kw * sch.ewh_on[g] for g, e in enumerate(p.ewh_groups)
        )
        v_mean = v_mean + np.asarray(row.coef_pv_per_kw) @ (mean - sch.pv_shed_kw)
        shift = np.asarray(row.coef_pv_per_kw) @ (peak - mean)
        v_peak = v_mean + shift
        if ("grid_row_upper", i) not in broken:
            assert np.all(v_peak[shift > 0] <= row.upper + 1e-5)
        if ("grid_row_lower", i) not in broken:
            assert np.all(v_peak[shift < 0] >= row.lower - 1e-5)


def total(r) -> float:
    return r.objective_eur + r.slack_penalty_eur


@pytest.mark.parametrize("seed", range(30))
@pytest.mark.parametrize("rows", [True, False])
def test_routes_agree_with_peak(seed: int, rows: bool) -> None:
    p = spiky(random_problem(seed), seed)
    if not rows:
        p = dataclasses.replace(p, grid_rows=())
    res = {route: solve(p, SolverOptions(route=route, mip_rel_gap=GAP)) for route in ROUTES}
    statuses = {r.status for r in res.values()}
    assert statuses in ({SolveStatus.OPTIMAL}, {SolveStatus.INFEASIBLE}), statuses
    if statuses == {SolveStatus.INFEASIBLE}:
        return
    ref = total(res["highs"])
    for route, r in res.items():
        assert total(r) == pytest.approx(ref, rel=2 * GAP, abs=1e-6), route
        check_invariants(p, r)
        peak_holds(p, r)


def test_the_peak_costs_at_least_the_mean() -> None:
    # a tighter problem: the optimum at the peak is never cheaper than at the mean
    for seed in range(20):
        base = dataclasses.replace(random_problem(seed), grid_rows=())
        a = solve(base, SolverOptions(route="highs", mip_rel_gap=GAP))
        b = solve(spiky(base, seed), SolverOptions(route="highs", mip_rel_gap=GAP))
        if a.status == b.status == SolveStatus.OPTIMAL:
            assert total(b) >= total(a) - 1e-6


def test_rows_at_the_peak_are_reported_as_planned() -> None:
    for seed in range(10):
        p = spiky(random_problem(seed), seed)
        r = solve(p, SolverOptions(route="fast", mip_rel_gap=GAP))
        if r.schedule is None:
            continue
        # the fallbacks' check of a schedule sees the rows as the solver planned them
        mine = {(v.limit, v.row) for v in grid_row_violations(p, r.schedule)}
        assert mine == {(v.limit, v.row) for v in r.violations if v.row is not None}


def test_transformer_spike_only_where_the_backflow_limit_can_bind() -> None:
    load = np.array([10.0, 0.0, 0.0])
    pv = np.array([[4.0, 4.0, 0.0]])
    spike = np.array([[3.0, 3.0, 0.0]])
    # step 0: 10 - 7 = 3 >= -5, cannot bind; step 1: 0 - 7 < -5, can; step 2: no PV
    assert transformer_spike_kw(load, pv, spike, -5.0).tolist() == [0.0, 3.0, 0.0]


def test_row_spike_only_toward_a_reachable_bound() -> None:
    p = random_problem(3)
    pp = prepare(p)
    spike = np.zeros_like(pp.pv_kw)
    assert np.array_equal(
        row_spike_shift(pp.rows, pp.p_ewh_kw, pp.pv_kw, spike), np.zeros_like(pp.rows.constant)
    )


def test_safe_rule_sheds_for_the_peak() -> None:
    low = safe_rule(two_steps(None))
    assert np.allclose(low.pv_shed_kw, 0.0) and low.p_transformer_kw.min() >= -5.0 - 1e-9
    high = safe_rule(two_steps([7.0, 7.0]))
    assert np.all(high.p_transformer_kw >= -5.0 - 1e-9)  # at the peak
    # 2 kW too much at each step: heated or shed
    assert high.pv_shed_kw.sum() + 2.0 * high.ewh_on.sum() == pytest.approx(4.0, abs=1e-9)


@pytest.mark.parametrize(
    ("peak", "message"),
    [
        (np.array([3.0, 4.0]), "must be >= p_forecast_kw"),
        (np.array([np.nan, 5.0]), "NaN"),
        (np.array([5.0, 5.0, 5.0]), "must have shape (2,)"),
        (np.array([9.0, 5.0]), "must be <= p_rated_kw"),
    ],
)
def test_bad_peak_is_named(peak: np.ndarray, message: str) -> None:
    p = two_steps(None)
    bad = with_peak(p, [peak])
    with pytest.raises(ProblemValidationError) as exc:
        assert_valid_problem(bad)
    text = str(exc.value)
    assert "pv_groups[0].p_peak_kw" in text and message in text


def test_mode_controller_slices_the_peak() -> None:
    p = hourly(
        price=[10.0] * 24, load=[1.0] * 24, ewh=[{"p": 1.0, "cap": 4.0}], pv=[([2.0] * 24, PvControl.RAMP)]
    )
    pv = dataclasses.replace(p.pv_groups[0], p_rated_kw=5.0, p_peak_kw=np.arange(24, dtype=float) * 0.1 + 2.0)
    day = dataclasses.replace(p, start_step=0, pv_groups=(pv,))
    sub = ModePolicy(Mode.MPC, dt_min=60.0).problem_at(day, 20)
    assert sub.pv_groups[0].p_peak_kw.tolist() == pytest.approx([4.0, 4.1, 4.2, 4.3])


def test_make_pv_groups_sums_the_peaks() -> None:
    groups = make_pv_groups(
        [[0, 1]],
        np.array([2.0, 3.0]),
        np.array([[1.0, 0.5], [1.0, 1.5]]),
        p_peak_kw=np.array([[1.5, 1.0], [2.0, 2.5]]),
    )
    assert isinstance(groups[0], PvGroup)
    assert groups[0].p_peak_kw.tolist() == [3.5, 3.5]
    with pytest.raises(ProblemValidationError):
        make_pv_groups([[0]], np.array([2.0]), np.array([[1.0]]), p_peak_kw=np.array([[1.0, 2.0]]))
