"""State-graph ("flow") formulation of the EWH groups, used by the fast route on coupled problems.

Each group's feasible plans are the source-to-sink paths of a layered graph whose nodes are the DP
states ``(k, C[k], B[k-1])`` (step boundary, on-steps so far, last state) of :mod:`controller.dp`, with
one arc per decision ``B[k]`` in {0, 1}. Arc costs carry the spot price, the switching penalty and the
soft-SoC penalties; the hard SoC limits are the node set itself. A unit flow per group with
``B[g, k] = sum of the group's "on" arcs of step k`` describes exactly the same plans as eq. (2)-(7) (for
integral B the path is unique), but its LP relaxation is the convex hull of each group's plans, far
tighter than the compact form with switching variables. Only eq. (1) couples the groups.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.formulation import PENALTY_SOC_EUR_PER_KWH, PENALTY_TERMINAL_EUR_PER_KWH, Prepared


@dataclass(frozen=True)
class StateGraph:
    """Arcs of all groups' state graphs.

    Attributes
    ----------
    n_nodes : number of live nodes.
    arc_src, arc_dst : (A,) node ids.
    arc_group, arc_step : (A,) group and step ``k`` of the decision.
    arc_on : (A,) bool, the decision ``B[k] = 1``.
    arc_cost_eur : (A,) cost of the arc [EUR].
    node_step : (n_nodes,) step boundary of each node.
    """

    n_nodes: int
    arc_src: np.ndarray
    arc_dst: np.ndarray
    arc_group: np.ndarray
    arc_step: np.ndarray
    arc_on: np.ndarray
    arc_cost_eur: np.ndarray
    node_step: np.ndarray


def build_graph(pp: Prepared) -> StateGraph:
    """Live nodes (reachable from the start and able to reach the end) and their arcs."""
    g, n = pp.g, pp.n
    w = n + 1
    c = np.arange(w)
    # state-cost of being at count c at boundary k (soft SoC penalty), (G, N+1, W)
    alive = np.zeros((g, n + 1, w, 2), dtype=bool)
    inside = (c[None, None, :] >= pp.lo[:, :, None]) & (c[None, None, :] <= pp.hi[:, :, None])
    alive[np.arange(g), 0, 0, pp.on_before.astype(int)] = True
    for k in range(n):
        cur = alive[:, k]
        nxt = np.zeros((g, w, 2), dtype=bool)
        nxt[:, :, 0] = cur[:, :, 0] | cur[:, :, 1]
        nxt[:, 1:, 1] = cur[:, :-1, 0] | cur[:, :-1, 1]
        alive[:, k + 1] = nxt & inside[:, k + 1, :, None]
    for k in range(n - 1, -1, -1):
        nxt = alive[:, k + 1]
        can0 = nxt[:, :, 0]
        can1 = np.zeros((g, w), dtype=bool)
        can1[:, :-1] = nxt[:, 1:, 1]
        alive[:, k] &= (can0 | can1)[:, :, None]
    nid = np.full(alive.shape, -1, dtype=np.int64)
    n_nodes = int(alive.sum())
    nid[alive] = np.arange(n_nodes)
    node_step = np.nonzero(alive)[1]
    soc = (
        pp.soc0_kwh[:, None, None]
        + pp.e_step_kwh[:, None, None] * c[None, None, :]
        - pp.cum_draw_kwh[:, :, None]
    )
    state_cost = np.where(pp.soc_soft[:, None, None], PENALTY_SOC_EUR_PER_KWH * np.maximum(-soc, 0.0), 0.0)
    state_cost[:, 0] = 0.0
    tpen = PENALTY_TERMINAL_EUR_PER_KWH * np.maximum(pp.soc_term_kwh[:, None] - soc[:, -1], 0.0)
    state_cost[:, -1] += np.where(pp.term_soft[:, None], tpen, 0.0)
    on_cost = pp.p_ewh_kw[:, None] * pp.price_eur_per_kwh[None, :] * pp.dt_h
    # every arc at once, ordered by (step, decision, group, count, last state): alive at both ends
    src_alive = alive[:, :n]  # (G, N, W, 2)
    dst_alive = np.zeros((2, g, n, w), dtype=bool)  # (decision, G, N, W): the node the decision leads to
    dst_alive[0] = alive[:, 1:, :, 0]
    dst_alive[1, :, :, :-1] = alive[:, 1:, 1:, 1]
    ok = src_alive.transpose(1, 0, 2, 3)[:, None] & dst_alive.transpose(2, 0, 1, 3)[:, :, :, :, None]
    stp, b_new, grp, cnt, b_old = np.nonzero(ok)  # (N, 2, G, W, 2) in C order
    c_new = cnt + b_new
    cost = b_new * on_cost[grp, stp] + pp.c_sw_eur * (b_old != b_new) + state_cost[grp, stp + 1, c_new]
    return StateGraph(
        n_nodes=n_nodes,
        arc_src=nid[grp, stp, cnt, b_old],
        arc_dst=nid[grp, stp + 1, c_new, b_new],
        arc_group=grp,
        arc_step=stp,
        arc_on=b_new == 1,
        arc_cost_eur=cost,
        node_step=node_step,
    )


def prune(graph: StateGraph, adj_cost_eur: np.ndarray, slack_eur: np.ndarray, n_groups: int) -> StateGraph:
    """Reduced-cost fixing: drop every arc that no plan within ``slack_eur`` of its group's best uses.

    Parameters
    ----------
    graph : the state graphs.
    adj_cost_eur : (A,) arc costs adjusted by the coupling duals (Lagrangian costs) [EUR].
    slack_eur : (G,) allowed excess over each group's cheapest Lagrangian path [EUR]; with
        ``slack = upper bound - Lagrangian bound`` no arc of a plan better than the upper bound is lost.
    n_groups : number of groups G.
    """
    n_nodes = graph.n_nodes
    order = np.argsort(graph.arc_step, kind="stable")
    steps = graph.arc_step[order]
    bounds = np.searchsorted(steps, np.arange(steps.max() + 2)) if steps.size else np.zeros(1, dtype=np.int64)
    fwd = np.full(n_nodes, np.inf)
    start = graph.node_step == 0
    fwd[start] = 0.0
    for k in range(bounds.size - 1):
        sel = order[bounds[k] : bounds[k + 1]]
        np.minimum.at(fwd, graph.arc_dst[sel], fwd[graph.arc_src[sel]] + adj_cost_eur[sel])
    bwd = np.full(n_nodes, np.inf)
    end = graph.node_step == graph.node_step.max()
    bwd[end] = 0.0
    for k in range(bounds.size - 2, -1, -1):
        sel = order[bounds[k] : bounds[k + 1]]
        np.minimum.at(bwd, graph.arc_src[sel], bwd[graph.arc_dst[sel]] + adj_cost_eur[sel])
    best = np.full(n_groups, np.inf)
    np.minimum.at(
        best, graph.arc_group, np.where(graph.node_step[graph.arc_src] == 0, bwd[graph.arc_src], np.inf)
    )
    through = fwd[graph.arc_src] + adj_cost_eur + bwd[graph.arc_dst]
    tol = 1e-9 * np.maximum(1.0, np.abs(best))
    keep = through - best[graph.arc_group] <= slack_eur[graph.arc_group] + tol[graph.arc_group]
    return StateGraph(
        n_nodes=graph.n_nodes,
        arc_src=graph.arc_src[keep],
        arc_dst=graph.arc_dst[keep],
        arc_group=graph.arc_group[keep],
        arc_step=graph.arc_step[keep],
        arc_on=graph.arc_on[keep],
        arc_cost_eur=graph.arc_cost_eur[keep],
        node_step=graph.node_step,
    )
