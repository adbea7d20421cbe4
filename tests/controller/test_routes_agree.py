"""The fast, bulk-HiGHS and Pyomo routes reach the same optimum on random instances (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.formulation import prepare
from controller.highs_route import solve_model
from controller.milp_model import build
from controller.problem import ControlProblem, EwhGroup, PvControl, PvGroup, SolverOptions
from controller.solve import solve
from tests.controller.helpers import check_invariants

GAP = 1e-6


@st.composite
def problems(draw: st.DrawFn) -> ControlProblem:
    n = draw(st.integers(2, 8))
    n_ewh = draw(st.integers(1, 3))
    n_pv = draw(st.integers(0, 3))
    grouped_pv = draw(st.booleans())
    c_sw = draw(st.sampled_from([0.0, 0.03, 0.2]))
    seed = draw(st.integers(0, 2**31 - 1))
    tight = draw(st.booleans())
    rng = np.random.default_rng(seed)
    price = rng.uniform(-20, 120, n)
    load = rng.uniform(0, 8, n)
    ewh = []
    for _ in range(n_ewh):
        p = float(rng.choice([1.0, 2.0, 3.0]))
        cap = float(rng.uniform(1, 8))
        draws = rng.uniform(0, 1.5 if tight else 0.6, n) * (rng.random(n) < 0.6)
        ewh.append(
            EwhGroup(
                p_rated_kw=p,
                soc_kwh=float(rng.uniform(0, cap)),
                soc_max_kwh=cap,
                draw_kwh=draws,
                soc_terminal_min_kwh=float(rng.uniform(0, 1.5)),
                on_before=bool(rng.integers(2)),
            )
        )
    pv = []
    for _ in range(n_pv):
        f = rng.uniform(0, 6, n) * (rng.random(n) < 0.7)
        ctl = PvControl.ON_OFF if grouped_pv else PvControl.RAMP
        pv.append(PvGroup(float(f.max()) if f.size else 0.0, f, ctl))
    return ControlProblem(
        start_step=24 - n,
        price_eur_per_mwh=price,
        p_load_kw=load,
        ewh_groups=tuple(ewh),
        pv_groups=tuple(pv),
        p_min_kw=float(rng.uniform(-8, -1)),
        p_max_kw=float(rng.uniform(6, 14)),
        c_sw_eur=c_sw,
        dt_min=60.0,
        ignore_grid=draw(st.booleans()) and draw(st.booleans()),
    )


def total(r) -> float:
    return r.objective_eur + r.slack_penalty_eur


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_fast_equals_plain_highs(p: ControlProblem) -> None:
    fast = solve(p, SolverOptions(route="fast", mip_rel_gap=GAP))
    plain = solve(p, SolverOptions(route="highs", mip_rel_gap=GAP))
    assert fast.status.value == "optimal" and plain.status.value == "optimal"
    assert total(fast) == pytest.approx(total(plain), rel=2 * GAP, abs=1e-6)
    check_invariants(p, fast)
    check_invariants(p, plain)
    # a MIP start (here the plain route's plan) seeds the fast route's columns and changes nothing
    assert plain.schedule is not None
    seeded = solve(p, SolverOptions(route="fast", mip_rel_gap=GAP, mip_start_ewh_on=plain.schedule.ewh_on))
    assert total(seeded) == pytest.approx(total(plain), rel=2 * GAP, abs=1e-6)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_pyomo_equals_plain_highs(p: ControlProblem) -> None:
    ref = solve(p, SolverOptions(route="pyomo", mip_rel_gap=GAP))
    plain = solve(p, SolverOptions(route="highs", mip_rel_gap=GAP))
    assert ref.status.value == "optimal"
    assert total(ref) == pytest.approx(total(plain), rel=2 * GAP, abs=1e-6)
    check_invariants(p, ref)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_state_graph_formulation_equals_compact(p: ControlProblem) -> None:
    pp = prepare(p)
    a = solve_model(build(pp, flow=True), 10.0, GAP, 1)
    b = solve_model(build(pp, rounded=True, aggregate_ramp=True), 10.0, GAP, 1)
    assert total(a) == pytest.approx(total(b), rel=2 * GAP, abs=1e-6)
