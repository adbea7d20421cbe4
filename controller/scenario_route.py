"""The ``scenario`` mode: the lowest expected cost over the PV scenarios.

Two formulations (``Uncertainty.recourse``):

* ``"shed"`` (default): one heater plan for the whole horizon, the PV shed per scenario (the cheapest
  shed of each scenario given the plan: at each step the backflow below ``p_min_kw`` taken from the ramp
  groups, exact without grid rows and on/off groups; with them a HiGHS run with the heaters fixed). The
  plan is chosen among candidates by its expected cost over the scenarios: the deterministic plans of
  the point forecast and of the limits planned against the scenarios' :data:`CANDIDATE_LEVELS`
  quantiles (:mod:`controller.quantile_plan`), each solved by the chosen route. The point forecast's
  plan is a candidate, so the chosen plan never costs more in expectation than the deterministic MPC's;
  that it is the best over *every* plan is not proven (a test checks it against enumeration on a small
  problem). Cost: one solve per distinct candidate (one at night), a few milliseconds per evaluation.
* ``"full"``: the two-stage stochastic MILP. The plain bulk MILP of :mod:`controller.milp_model` is built
  once per scenario ``j`` (the problem with the scenario's PV as its forecast) and stacked
  block-diagonally with each copy's cost weighted ``1/K``, plus the non-anticipativity rows: for every
  step ``k < shared_steps``, every EWH group's ``B[g, k]``, every ramp PV group's shed and every on/off
  PV group's ``z[s, k]`` equal those of scenario 0; the later steps adapt to each scenario. Exact for
  this formulation (HiGHS on the whole model, the gap of the options), but HiGHS needs far longer than an
  hourly answer allows on a feeder of 20 heaters (docs/controller.md).

The ``full`` result carries the expected objective parts over the scenarios and, as its schedule, the
plan of the scenario whose PV is nearest the point forecast, evaluated on the point forecast (its first
``shared_steps`` steps are every scenario's). The ``shed`` result is the chosen candidate's heater plan with
the shed the point forecast needs for it, evaluated on the point forecast (so the answer's PV setpoints are
the point forecast minus that shed), its route ``scenario/<route>``, its termination naming the candidate
and its expected cost.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from controller.formulation import Prepared, build_result, evaluate, prepare
from controller.highs_adapter import LinearProgram
from controller.highs_route import prepared_solver
from controller.milp_model import MilpModel, build, plan_of
from controller.problem import ControlProblem, SolverOptions
from controller.quantile_plan import peak_over_kw, with_planning_curve
from controller.result import SolveResult, SolveStatus
from controller.uncertainty import UncertaintyMode

#: Quantile levels of the scenarios whose planned-against curves give ``scenario`` mode's candidate plans
#: (beside the point forecast) [-]. Lower levels plan against curves close to the point forecast's, and
#: their plans changed no closed-loop result measured (docs/decisions.md).
CANDIDATE_LEVELS = (0.9, 1.0)


def scenario_problems(problem: ControlProblem) -> list[ControlProblem]:
    """One deterministic problem per scenario of ``problem.uncertainty`` (the scenario's PV as forecast,
    a minute spike of the point forecast kept on top of it)."""
    u = problem.uncertainty
    assert u is not None and u.scenarios_kw is not None
    scen = np.asarray(u.scenarios_kw, dtype=float)
    n = problem.n_steps
    out = []
    for j in range(scen.shape[0]):
        groups = []
        for s, v in enumerate(problem.pv_groups):
            pv_j = scen[j, s].reshape(n)
            peak = None if v.p_peak_kw is None else peak_over_kw(v, pv_j, pv_j)
            groups.append(dataclasses.replace(v, p_forecast_kw=pv_j.copy(), p_peak_kw=peak))
        out.append(dataclasses.replace(problem, pv_groups=tuple(groups), uncertainty=None))
    return out


def _shared_columns(model: MilpModel, shared: int) -> np.ndarray:
    """Columns of one copy whose value every scenario shares: B, ramp shed and z of the first steps."""
    lay, pp = model.layout, model.pp
    n = pp.n
    k = np.arange(min(shared, n))
    cols = [lay.b + g * n + k for g in range(pp.g)]
    nb = lay.steps_min.size
    pos = np.flatnonzero(np.isin(lay.steps_min, k))  # shedding columns of the first steps
    for j in range(lay.n_ramp_cols):
        cols.append(lay.shed + j * nb + pos)
    for j in range(lay.onoff_idx.size):
        cols.append(lay.z + j * nb + pos)
    return np.concatenate(cols).astype(np.int64) if cols else np.zeros(0, dtype=np.int64)


def stack(models: list[MilpModel], shared: int) -> tuple[LinearProgram, np.ndarray]:
    """The stacked model of the scenario copies and each copy's first column, ((K+1,) offsets)."""
    k = len(models)
    offsets = np.cumsum([0, *(m.lp.n_col for m in models)])
    cost = np.concatenate([m.lp.cost / k for m in models])
    a_blocks = sp.block_diag([m.lp.a for m in models], format="csc")
    cols0 = _shared_columns(models[0], shared)
    na = []
    for j in range(1, k):
        cols_j = _shared_columns(models[j], shared)
        m = cols0.size
        rows = np.concatenate([np.arange(m), np.arange(m)])
        cols = np.concatenate([cols0 + offsets[0], cols_j + offsets[j]])
        vals = np.concatenate([np.ones(m), -np.ones(m)])
        na.append(sp.csc_matrix((vals, (rows, cols)), shape=(m, int(offsets[-1]))))
    a = sp.vstack([a_blocks, *na], format="csc") if na else a_blocks
    n_na = sum(x.shape[0] for x in na)
    lp = LinearProgram(
        cost=cost,
        col_lower=np.concatenate([m.lp.col_lower for m in models]),
        col_upper=np.concatenate([m.lp.col_upper for m in models]),
        a=a,
        row_lower=np.concatenate([*(m.lp.row_lower for m in models), np.zeros(n_na)]),
        row_upper=np.concatenate([*(m.lp.row_upper for m in models), np.zeros(n_na)]),
        integer=np.concatenate([np.asarray(m.lp.integer, dtype=bool) for m in models]),
    )
    return lp, offsets


def _cost_parts(pp: Prepared, on: np.ndarray, shed_kw: np.ndarray) -> tuple[float, float, float, float]:
    """Spot, shed, switching cost and slack penalty of a plan on ``pp`` [EUR]."""
    ev = evaluate(pp, on, shed_kw)
    return tuple(float(ev[k]) for k in ("spot", "shed", "sw", "penalty"))  # type: ignore[return-value,arg-type]


def _recourse_shed_kw(pp: Prepared, on: np.ndarray) -> np.ndarray:
    """(S, N) the cheapest PV shed of plan ``on`` on ``pp`` without grid rows and on/off groups [kW]:
    at each step the backflow below ``p_min_kw`` shed from the ramp groups pro rata to their PV (every
    kW shed costs the same), what they cannot cover left to the slack."""
    e = pp.p_ewh_kw @ np.asarray(on, dtype=float)
    p_tr = pp.p_load_kw - pp.p_pv_kw + e
    total = pp.pv_kw.sum(axis=0)
    need = np.minimum(np.maximum(pp.p_min_kw - p_tr, 0.0), total)
    frac = np.divide(need, total, out=np.zeros_like(need), where=total > 0)
    return pp.pv_kw * frac[None, :]


def _closed_form(pp: Prepared) -> bool:
    """Whether a plan's cheapest shed on ``pp`` is :func:`_recourse_shed_kw` (no grid rows, no on/off
    groups)."""
    return pp.rows.n_rows == 0 and not pp.pv_on_off.any()


def recourse_shed_kw(pp: Prepared, on: np.ndarray, options: SolverOptions) -> np.ndarray:
    """(S, N) the cheapest PV shed of heater plan ``on`` on ``pp`` [kW]: in closed form without grid rows
    and on/off groups, else by HiGHS with the heaters fixed (zeros if that run finds nothing)."""
    if _closed_form(pp):
        return _recourse_shed_kw(pp, on)
    model, out = _fixed_plan_run(pp, on, options)
    return plan_of(model, out.x)[1] if out.x is not None else np.zeros((pp.s, pp.n))


def _fixed_plan_run(pp: Prepared, on: np.ndarray, options: SolverOptions):
    """The bulk model of ``pp`` with the heaters fixed at ``on``, and its HiGHS outcome."""
    model = build(pp, rounded=False)
    lay = model.layout
    b = np.asarray(np.rint(on), dtype=float).ravel()
    lo, hi = model.lp.col_lower.copy(), model.lp.col_upper.copy()
    lo[lay.b : lay.b + b.size] = b
    hi[lay.b : lay.b + b.size] = b
    fixed = dataclasses.replace(model.lp, col_lower=lo, col_upper=hi)
    return model, prepared_solver(fixed, options.time_limit_s, 1e-6, 1).run()


def _fixed_plan_cost(pp: Prepared, on: np.ndarray, options: SolverOptions) -> float:
    """Objective plus penalties of plan ``on`` on ``pp`` with the PV shed chosen optimally [EUR]."""
    if _closed_form(pp):
        return float(sum(_cost_parts(pp, on, _recourse_shed_kw(pp, on))))
    _, out = _fixed_plan_run(pp, on, options)
    return float(out.objective) if out.x is not None else math.inf


def expected_cost_eur(problems_pp: list[Prepared], on: np.ndarray, options: SolverOptions) -> float:
    """Mean over the scenarios of plan ``on``'s objective plus penalties, PV shed per scenario [EUR]."""
    return float(np.mean([_fixed_plan_cost(pp, on, options) for pp in problems_pp]))


def candidate_problems(problem: ControlProblem) -> list[ControlProblem]:
    """The deterministic problems whose plans ``scenario`` mode chooses among: the point forecast and the
    limits planned against the scenarios' :data:`CANDIDATE_LEVELS` quantiles (each only where it plans
    against other PV than the candidates before it, e.g. not at night)."""
    u = problem.uncertainty
    assert u is not None
    point = dataclasses.replace(problem, uncertainty=None)
    out = [point]
    seen = [_peaks(point)]
    for level in CANDIDATE_LEVELS:
        chance = dataclasses.replace(u, mode=UncertaintyMode.CHANCE, level=level)
        cand = with_planning_curve(dataclasses.replace(problem, uncertainty=chance))
        peaks = _peaks(cand)
        if not any(np.array_equal(peaks, other) for other in seen):  # a curve that changes the problem
            out.append(cand)
            seen.append(peaks)
    return out


def _peaks(p: ControlProblem) -> np.ndarray:
    """(S, N) what each PV group's limits are planned against [kW] (its peak, else its mean)."""
    return np.array(
        [v.p_forecast_kw if v.p_peak_kw is None else v.p_peak_kw for v in p.pv_groups], dtype=float
    ).reshape(len(p.pv_groups), p.n_steps)


def solve_scenarios(
    problem: ControlProblem,
    options: SolverOptions,
    solve_one: Callable[[ControlProblem, SolverOptions], SolveResult],
) -> SolveResult:
    """Solve a valid ``scenario``-mode problem: by candidate plans (``recourse="shed"``, default; each
    candidate solved by ``solve_one``, a deterministic route) or as the stacked two-stage MILP
    (``recourse="full"``); see the module docstring."""
    u = problem.uncertainty
    assert u is not None
    if u.recourse == "full":
        return solve_two_stage(problem, options)
    t0 = time.perf_counter()
    scen_pp = [prepare(p) for p in scenario_problems(problem)]
    best: tuple[float, SolveResult, int] | None = None
    cands = candidate_problems(problem)
    for i, cand in enumerate(cands):
        res = solve_one(cand, options)
        if res.schedule is None:
            continue
        cost = expected_cost_eur(scen_pp, res.schedule.ewh_on, options)
        if best is None or cost < best[0]:
            best = (cost, res, i)
    seconds = time.perf_counter() - t0
    pp_point = prepare(cands[0])  # the point forecast's problem
    if best is None:
        return build_result(
            pp_point, None, None, SolveStatus.NO_SOLUTION, "no candidate plan", math.inf, seconds, "scenario"
        )
    cost, res, i = best
    # the chosen heaters with the shed the point forecast needs: the answer's PV setpoints are the point
    # forecast minus it, the plan of the point forecast's problem
    on = np.asarray(res.schedule.ewh_on, dtype=float)  # type: ignore[union-attr]
    point = build_result(
        pp_point, on, recourse_shed_kw(pp_point, on, options), res.status, res.termination, res.mip_gap,
        seconds, res.route,
    )  # fmt: skip
    return dataclasses.replace(
        point,
        route=f"scenario/{res.route}",
        termination=f"{res.termination}; candidate {i} of {len(cands)} (0: the point forecast), "
        f"expected cost {cost:.4f} EUR",
        solve_seconds=seconds,
        objective_bound_eur=math.nan,
    )


def solve_two_stage(problem: ControlProblem, options: SolverOptions) -> SolveResult:
    """The stacked two-stage MILP of every scenario, first ``shared_steps`` shared, solved by HiGHS."""
    t0 = time.perf_counter()
    u = problem.uncertainty
    assert u is not None
    problems = scenario_problems(problem)
    pps = [prepare(p) for p in problems]
    models = [build(pp, rounded=True) for pp in pps]
    lp, offsets = stack(models, int(u.shared_steps))
    out = prepared_solver(
        lp, options.time_limit_s, options.mip_rel_gap, options.threads, options.mip_max_nodes
    ).run()
    seconds = time.perf_counter() - t0
    pp_point = prepare(dataclasses.replace(problem, uncertainty=None))
    if out.x is None:
        return build_result(
            pp_point, None, None, out.status, out.termination, out.mip_gap, seconds, "scenario"
        )
    plans = [plan_of(m, out.x[offsets[j] : offsets[j + 1]]) for j, m in enumerate(models)]
    parts = np.array([_cost_parts(pp, *pl) for pp, pl in zip(pps, plans, strict=True)]).mean(axis=0)
    point = pp_point.pv_kw.sum(axis=0)
    nearest = int(np.argmin([np.abs(pp.pv_kw.sum(axis=0) - point).sum() for pp in pps]))
    res = build_result(
        pp_point, *plans[nearest], out.status, out.termination, out.mip_gap, seconds, "scenario"
    )
    spot, shed, sw, pen = (float(x) for x in parts)
    return dataclasses.replace(
        res,
        objective_eur=spot + shed + sw,
        spot_cost_eur=spot,
        shed_cost_eur=shed,
        switching_cost_eur=sw,
        slack_penalty_eur=pen,
        objective_bound_eur=out.bound,
    )


__all__ = [
    "CANDIDATE_LEVELS",
    "candidate_problems",
    "expected_cost_eur",
    "scenario_problems",
    "solve_scenarios",
    "solve_two_stage",
    "stack",
]
