"""Rounding (MIR) cuts on eq. (1): valid for every integer plan, tighter bound, same optimum."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

import controller.colgen as colgen
from controller.formulation import Prepared, binding_steps, prepare
from controller.highs_route import solve_model
from controller.milp_model import build
from controller.problem import ControlProblem, EwhGroup, PvControl, PvGroup, SolverOptions
from controller.rounding_cuts import RoundingCuts, envelope_facets, hull_class, rounding_cuts
from controller.solve import solve
from tests.controller.helpers import check_invariants

GAP = 1e-6


def cuts_hold(
    cuts: RoundingCuts, pp: Prepared, on: np.ndarray, shed_kw: np.ndarray, tol: float = 1e-7
) -> bool:
    """Whether an integer plan satisfies every cut (valid cuts hold on every feasible plan).

    ``on`` is (G, N) bool, ``shed_kw`` (S, N); the grid slacks are the smallest that make eq. (1) hold.
    """
    on = np.asarray(on, dtype=float)
    k_on = on.sum(axis=0)
    base = pp.p_load_kw - pp.p_pv_kw
    p_tr = base + pp.p_ewh_kw @ on + shed_kw.sum(axis=0)
    under = np.maximum(pp.p_min_kw - p_tr, 0.0)
    over = np.maximum(p_tr - pp.p_max_kw, 0.0)
    s = cuts.step_min
    lhs_min = shed_kw.sum(axis=0)[s] + under[s] + cuts.coef_min_kw * k_on[s]
    x = cuts.step_max
    lhs_max = cuts.coef_max_kw * k_on[x] - over[x]
    k = cuts.step_shed
    onoff = np.flatnonzero(pp.pv_on_off)
    m_off = (shed_kw[onoff][:, k] > 0).sum(axis=0) if onoff.size else np.zeros(k.size)
    ramp_shed = shed_kw[~pp.pv_on_off].sum(axis=0)
    lhs_shed = (pp.p_ewh_kw @ on)[k] + ramp_shed[k] + under[k] + cuts.coef_shed_kw * m_off
    h = cuts.step_hull
    f_h = pp.pv_kw[:, h]
    in_class = hull_class(f_h, pp.pv_on_off, cuts.pv_hull_kw)
    m_class = ((shed_kw[:, h] > 0) & in_class).sum(axis=0)
    other_shed = np.where(in_class, 0.0, shed_kw[:, h]).sum(axis=0)
    lhs_hull = cuts.coef_hull_on_kw * k_on[h] + cuts.coef_hull_off_kw * m_class + other_shed + under[h]
    return bool(
        np.all(lhs_min >= cuts.rhs_min_kw - tol)
        and np.all(lhs_max <= cuts.rhs_max_kw + tol)
        and np.all(lhs_shed >= cuts.rhs_shed_kw - tol)
        and np.all(lhs_hull >= cuts.rhs_hull_kw - tol)
    )


def one_step_problem(need_kw: float, n_ewh: int = 2) -> ControlProblem:
    """One hour, ``n_ewh`` heaters of 1 kW at 100 EUR/MWh, PV 3.5 kW, backflow limit -(3.5 - need) kW."""
    ewh = tuple(EwhGroup(1.0, 0.0, 5.0, np.zeros(1), 0.0, False) for _ in range(n_ewh))
    pv = (PvGroup(3.5, np.array([3.5]), PvControl.RAMP),)
    return ControlProblem(
        start_step=23,
        price_eur_per_mwh=np.array([100.0]),
        p_load_kw=np.zeros(1),
        ewh_groups=ewh,
        pv_groups=pv,
        p_min_kw=need_kw - 3.5,
        p_max_kw=50.0,
        c_sw_eur=0.0,
        dt_min=60.0,
    )


def test_hand_case_cut_closes_the_lp_gap(monkeypatch: pytest.MonkeyPatch) -> None:
    # need 1.5 kW from two 1 kW heaters: both on costs 0.2 EUR, one on + 0.5 kW shed 0.1 + 0.171 = 0.271;
    # the LP without cuts takes 1.5 heaters for 0.15 EUR, the cut shed + 0.5 K >= 1 makes it 0.2.
    p = one_step_problem(1.5)
    pp = prepare(p)
    can_max, can_min = binding_steps(pp)
    cuts = rounding_cuts(pp, can_max, can_min)
    assert cuts.step_min.tolist() == [0]
    assert cuts.coef_min_kw[0] == pytest.approx(0.5)
    assert cuts.rhs_min_kw[0] == pytest.approx(1.0)
    with_cuts = colgen.solve_colgen(pp, can_max, can_min, [np.zeros((2, 1), dtype=bool)], 10.0, GAP)
    assert with_cuts.upper_eur == pytest.approx(0.2)
    assert with_cuts.lower_eur == pytest.approx(0.2)
    monkeypatch.setattr(colgen, "rounding_cuts", lambda pp, a, b: rounding_cuts(pp, a & False, b & False))
    without = colgen.solve_colgen(pp, can_max, can_min, [np.zeros((2, 1), dtype=bool)], 10.0, GAP)
    assert without.lower_eur == pytest.approx(0.15)
    assert without.upper_eur == pytest.approx(0.2)


def test_whole_group_shedding_cut_hand_case() -> None:
    # two on_off PV groups of 2 kW, need 3 kW, one 1 kW heater: q = 1.5 groups, f = 0.5, so
    # heaters + ramp shed + under + 1.0 * (groups off) >= 2.0 (one group off leaves 1 kW to the heater)
    ewh = (EwhGroup(1.0, 0.0, 5.0, np.zeros(1), 0.0, False),)
    pv = tuple(PvGroup(2.0, np.array([2.0]), PvControl.ON_OFF) for _ in range(2))
    p = ControlProblem(
        start_step=23, price_eur_per_mwh=np.array([100.0]), p_load_kw=np.zeros(1), ewh_groups=ewh,
        pv_groups=pv, p_min_kw=-1.0, p_max_kw=50.0, c_sw_eur=0.0, dt_min=60.0,
    )  # fmt: skip
    pp = prepare(p)
    cuts = rounding_cuts(pp, *binding_steps(pp))
    assert cuts.step_shed.tolist() == [0]
    assert cuts.coef_shed_kw[0] == pytest.approx(1.0)
    assert cuts.rhs_shed_kw[0] == pytest.approx(2.0)
    # heater on + one group off (0.1 + 0.684 EUR) beats two groups off (1.368 EUR)
    r = solve(p, SolverOptions(mip_rel_gap=GAP))
    assert r.objective_eur == pytest.approx(0.1 + 0.342 * 2.0)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.5, 5.0),
    st.integers(1, 8),
    st.floats(0.5, 20.0),
    st.integers(1, 5),
    st.floats(0.1, 60.0),
    st.integers(0, 2**31 - 1),
)
def test_envelope_facets_are_the_convex_hull(
    p_kw: float, n_on: int, pv_kw: float, n_off: int, need_kw: float, seed: int
) -> None:
    # valid: every integer point with its smallest slack satisfies every facet
    a, b, c = envelope_facets(p_kw, n_on, pv_kw, n_off, need_kw)
    kk, mm = np.meshgrid(np.arange(n_on + 1.0), np.arange(n_off + 1.0), indexing="ij")
    kk, mm = kk.ravel(), mm.ravel()
    w = np.maximum(need_kw - p_kw * kk - pv_kw * mm, 0.0)
    assert np.all(a[:, None] * kk + b[:, None] * mm + w >= c[:, None] - 1e-9)
    # tight: with the facets the LP over the box has the integer optimum for any non-negative costs
    rng = np.random.default_rng(seed)
    for _ in range(5):
        cost = np.array([*rng.uniform(0, 3, 2), rng.uniform(0.01, 3)])
        a_ub = -np.column_stack(
            [np.concatenate([[p_kw], a]), np.concatenate([[pv_kw], b]), np.ones(a.size + 1)]
        )
        b_ub = -np.concatenate([[need_kw], c])
        lp = linprog(cost, a_ub, b_ub, bounds=[(0, n_on), (0, n_off), (0, None)], method="highs")
        assert lp.status == 0
        best = float(np.min(cost[0] * kk + cost[1] * mm + cost[2] * w))
        assert lp.fun == pytest.approx(best, rel=1e-7, abs=1e-7)


def test_no_cuts_for_unequal_powers_or_integral_rows() -> None:
    p = one_step_problem(1.0)  # need is a whole number of heaters: the row is integral already
    pp = prepare(p)
    assert rounding_cuts(pp, *binding_steps(pp)).size == 0
    q = one_step_problem(1.5)
    q = dataclasses.replace(q, ewh_groups=(q.ewh_groups[0], EwhGroup(2.0, 0.0, 5.0, np.zeros(1))))
    pq = prepare(q)
    assert rounding_cuts(pq, *binding_steps(pq)).size == 0


@st.composite
def equal_power_problems(draw: st.DrawFn) -> ControlProblem:
    n = draw(st.integers(2, 8))
    n_ewh = draw(st.integers(2, 4))
    grouped_pv = draw(st.booleans())
    c_sw = draw(st.sampled_from([0.0, 0.03, 0.2]))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    p_kw = float(rng.choice([1.0, 2.5]))
    ewh = []
    for _ in range(n_ewh):
        cap = float(rng.uniform(2, 8))
        ewh.append(
            EwhGroup(
                p_rated_kw=p_kw,
                soc_kwh=float(rng.uniform(0, cap)),
                soc_max_kwh=cap,
                draw_kwh=rng.uniform(0, 0.8, n) * (rng.random(n) < 0.6),
                soc_terminal_min_kwh=float(rng.uniform(0, 1.0)),
                on_before=bool(rng.integers(2)),
            )
        )
    # PV groups of one profile (the exact case of the whole-group cuts), of one profile within +-15 % (every
    # bus its own PV: the cuts by relaxation), or independent
    kind = draw(st.sampled_from(["identical", "similar", "independent"]))
    pv = []
    f0 = rng.uniform(0, 4, n) * (rng.random(n) < 0.8)
    for _ in range(draw(st.integers(1, 3))):
        if kind == "identical":
            f = f0.copy()
        elif kind == "similar":
            f = f0 * rng.uniform(0.85, 1.15, n)
        else:
            f = rng.uniform(0, 7, n) * (rng.random(n) < 0.8)
        pv.append(PvGroup(float(max(f.max(), 0.1)), f, PvControl.ON_OFF if grouped_pv else PvControl.RAMP))
    return ControlProblem(
        start_step=24 - n,
        price_eur_per_mwh=rng.uniform(-20, 120, n),
        p_load_kw=rng.uniform(0, 6, n),
        ewh_groups=tuple(ewh),
        pv_groups=tuple(pv),
        p_min_kw=float(rng.uniform(-6, -1)),
        p_max_kw=float(rng.uniform(4, 12)),
        c_sw_eur=c_sw,
        dt_min=60.0,
    )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(equal_power_problems(), st.integers(0, 2**31 - 1))
def test_cuts_hold_on_every_integer_plan(p: ControlProblem, seed: int) -> None:
    pp = prepare(p)
    cuts = rounding_cuts(pp, *binding_steps(pp))
    assume(cuts.size > 0)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        on = rng.random((pp.g, pp.n)) < rng.uniform(0.1, 0.9)
        shed = pp.pv_kw * rng.uniform(0, 1, pp.pv_kw.shape) * (rng.random(pp.pv_kw.shape) < 0.5)
        shed[pp.pv_on_off] = pp.pv_kw[pp.pv_on_off] * (rng.random((int(pp.pv_on_off.sum()), pp.n)) < 0.3)
        assert cuts_hold(cuts, pp, on, shed)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(equal_power_problems())
def test_fast_route_with_cuts_equals_plain_highs(p: ControlProblem) -> None:
    pp = prepare(p)
    assume(rounding_cuts(pp, *binding_steps(pp)).size > 0)
    fast = solve(p, SolverOptions(route="fast", mip_rel_gap=GAP))
    plain = solve(p, SolverOptions(route="highs", mip_rel_gap=GAP))
    assert fast.status.value == "optimal" and plain.status.value == "optimal"
    tot_fast = fast.objective_eur + fast.slack_penalty_eur
    tot_plain = plain.objective_eur + plain.slack_penalty_eur
    assert tot_fast == pytest.approx(tot_plain, rel=2 * GAP, abs=1e-6)
    check_invariants(p, fast)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(equal_power_problems())
def test_compact_model_with_cuts_has_the_same_optimum(p: ControlProblem) -> None:
    pp = prepare(p)
    can_max, can_min = binding_steps(pp)
    cuts = rounding_cuts(pp, can_max, can_min)
    assume(cuts.size > 0)
    kw = dict(rounded=True, rows_max=can_max, rows_min=can_min, aggregate_ramp=True)
    a = solve_model(build(pp, cuts=cuts, **kw), 10.0, GAP, 1)
    b = solve_model(build(pp, **kw), 10.0, GAP, 1)
    assert a.objective_eur + a.slack_penalty_eur == pytest.approx(
        b.objective_eur + b.slack_penalty_eur, rel=2 * GAP, abs=1e-6
    )
