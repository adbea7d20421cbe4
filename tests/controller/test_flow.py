"""The state graph of :mod:`controller.flow`: its nodes and arcs, built for every step at once, equal a
plain construction one node and one decision at a time, and the separable DP's optimal plans are paths of
it whose arc costs add up to the DP's cost."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings

from controller import dp
from controller.flow import build_graph
from controller.formulation import PENALTY_SOC_EUR_PER_KWH, PENALTY_TERMINAL_EUR_PER_KWH, Prepared, prepare
from controller.problem import ControlProblem
from tests.controller.test_routes_agree import problems


def _node_ids(pp: Prepared) -> np.ndarray:
    """(G, N+1, N+1, 2) id of each live node ``(group, boundary, count, last state)``, -1 if not live:
    reachable from the start and able to reach the end inside the count bounds, numbered in that order."""
    g, n = pp.g, pp.n
    w = n + 1
    inside = lambda gi, k, c: 0 <= c < w and pp.lo[gi, k] <= c <= pp.hi[gi, k]  # noqa: E731
    live = np.zeros((g, n + 1, w, 2), dtype=bool)
    for gi in range(g):
        live[gi, 0, 0, int(pp.on_before[gi])] = True
        for k in range(n):
            for c in range(w):
                if live[gi, k, c].any():
                    live[gi, k + 1, c, 0] |= inside(gi, k + 1, c)
                    if c + 1 < w:
                        live[gi, k + 1, c + 1, 1] |= inside(gi, k + 1, c + 1)
        for k in range(n - 1, -1, -1):
            for c in range(w):
                if not (live[gi, k + 1, c, 0] or (c + 1 < w and live[gi, k + 1, c + 1, 1])):
                    live[gi, k, c] = False
    nid = np.full(live.shape, -1, dtype=np.int64)
    nid[live] = np.arange(int(live.sum()))
    return nid


def _arc_cost(pp: Prepared, gi: int, k: int, c_new: int, b_old: int, b_new: int) -> float:
    """Cost of deciding ``b_new`` in step ``k`` from last state ``b_old``, arriving at count ``c_new``:
    spot, switching, and the soft SoC (and, at the horizon's end, terminal) penalty of the arrival state."""
    soc = pp.soc0_kwh[gi] + pp.e_step_kwh[gi] * c_new - pp.cum_draw_kwh[gi, k + 1]
    state = PENALTY_SOC_EUR_PER_KWH * max(-soc, 0.0) if pp.soc_soft[gi] else 0.0
    if k + 1 == pp.n and pp.term_soft[gi]:
        state += PENALTY_TERMINAL_EUR_PER_KWH * max(pp.soc_term_kwh[gi] - soc, 0.0)
    on_cost = pp.p_ewh_kw[gi] * pp.price_eur_per_kwh[k] * pp.dt_h
    return b_new * on_cost + pp.c_sw_eur * (b_old != b_new) + state


@settings(max_examples=30, deadline=None)
@given(problems())
def test_the_arcs_equal_a_construction_one_decision_at_a_time(p: ControlProblem) -> None:
    pp = prepare(p)
    graph = build_graph(pp)
    nid = _node_ids(pp)
    g, n, w = pp.g, pp.n, pp.n + 1
    ref: list[tuple[int, int, int, int, bool, float]] = []
    for k in range(n):  # the graph's order: step, decision, group, count, last state
        for b_new in (0, 1):
            for gi in range(g):
                for c in range(w):
                    for b_old in (0, 1):
                        c_new = c + b_new
                        if nid[gi, k, c, b_old] < 0 or c_new >= w or nid[gi, k + 1, c_new, b_new] < 0:
                            continue
                        src, dst = nid[gi, k, c, b_old], nid[gi, k + 1, c_new, b_new]
                        ref.append((src, dst, gi, k, b_new == 1, _arc_cost(pp, gi, k, c_new, b_old, b_new)))
    assert graph.n_nodes == int((nid >= 0).sum())
    assert graph.arc_src.size == len(ref)
    src, dst, grp, stp, on, cost = (np.array(col) for col in zip(*ref, strict=True))
    assert np.array_equal(graph.arc_src, src) and np.array_equal(graph.arc_dst, dst)
    assert np.array_equal(graph.arc_group, grp) and np.array_equal(graph.arc_step, stp)
    assert np.array_equal(graph.arc_on, on)
    assert np.allclose(graph.arc_cost_eur, cost, rtol=1e-12, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(problems())
def test_the_dp_plans_are_paths_of_the_graph(p: ControlProblem) -> None:
    pp = prepare(p)
    graph = build_graph(pp)
    nid = _node_ids(pp)
    on, cost = dp.solve_groups(pp)
    for gi in range(pp.g):
        count, last, total = 0, int(pp.on_before[gi]), 0.0
        for k in range(pp.n):
            b = int(on[gi, k])
            a = np.flatnonzero(
                (graph.arc_src == nid[gi, k, count, last]) & (graph.arc_dst == nid[gi, k + 1, count + b, b])
            )
            assert a.size == 1 and graph.arc_on[a[0]] == bool(b) and graph.arc_group[a[0]] == gi
            total += float(graph.arc_cost_eur[a[0]])
            count, last = count + b, b
        assert abs(total - float(cost[gi])) <= 1e-9 * max(1.0, abs(float(cost[gi])))
