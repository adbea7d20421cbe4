"""The per-group dynamic program against brute-force enumeration of every on/off plan (hypothesis)."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller import dp
from controller.formulation import PENALTY_SOC_EUR_PER_KWH, PENALTY_TERMINAL_EUR_PER_KWH, Prepared, prepare
from controller.problem import ControlProblem
from tests.controller.test_routes_agree import problems


def brute_force(pp: Prepared, i: int, extra_eur: np.ndarray) -> float:
    """Cheapest plan of group ``i`` by enumeration: spot cost, switching, soft SoC and terminal penalties
    and ``extra_eur`` (N, 2) per step off / on [EUR]; ``inf`` when no plan meets the count bounds."""
    best = np.inf
    e, soc0 = pp.e_step_kwh[i], pp.soc0_kwh[i]
    for bits in itertools.product((0, 1), repeat=pp.n):
        on = np.asarray(bits)
        count = np.concatenate([[0], np.cumsum(on)])
        if np.any(count < pp.lo[i]) or np.any(count > pp.hi[i]):
            continue
        cost = float(np.sum(on * pp.p_ewh_kw[i] * pp.price_eur_per_kwh * pp.dt_h))
        prev = np.concatenate([[int(pp.on_before[i])], on[:-1]])
        cost += pp.c_sw_eur * float(np.sum(on != prev))
        cost += float(np.sum(extra_eur[np.arange(pp.n), on]))
        soc = soc0 + e * count[1:] - pp.cum_draw_kwh[i, 1:]
        if pp.soc_soft[i]:
            cost += PENALTY_SOC_EUR_PER_KWH * float(np.sum(np.maximum(-soc, 0.0)))
        if pp.term_soft[i]:
            cost += PENALTY_TERMINAL_EUR_PER_KWH * max(pp.soc_term_kwh[i] - soc[-1], 0.0)
        best = min(best, cost)
    return best


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(), st.integers(0, 2**31 - 1), st.booleans())
def test_dp_finds_the_cheapest_plan_of_each_group(p: ControlProblem, seed: int, with_extra: bool) -> None:
    pp = prepare(p)
    rng = np.random.default_rng(seed)
    extra = rng.normal(0.0, 0.3, (pp.g, pp.n, 2)) if with_extra else np.zeros((pp.g, pp.n, 2))
    on, cost = dp.solve_groups(pp, extra if with_extra else None)
    for i in range(pp.g):
        ref = brute_force(pp, i, extra[i])
        if not np.isfinite(ref):
            assert not np.isfinite(cost[i])
            continue
        assert np.isclose(cost[i], ref, rtol=1e-9, atol=1e-9)
        count = np.concatenate([[0], np.cumsum(on[i])])
        assert np.all(count >= pp.lo[i]) and np.all(count <= pp.hi[i])  # the plan itself is feasible


@settings(max_examples=20, deadline=None)
@given(problems())
def test_dp_solves_a_subset_of_groups_with_their_own_extra_costs(p: ControlProblem) -> None:
    pp = prepare(p)
    extra = np.random.default_rng(3).normal(0.0, 0.3, (pp.g, pp.n, 2))
    whole_on, whole_cost = dp.solve_groups(pp, extra)
    last = np.array([pp.g - 1])
    part_on, part_cost = dp.solve_groups(pp, extra[last], groups=last)
    assert np.array_equal(part_on[0], whole_on[-1]) and part_cost[0] == whole_cost[-1]
