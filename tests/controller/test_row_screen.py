"""Exactness of the grid-row screen (controller/row_screen.py) and of the MIR cuts on grid-row sides
(controller/rounding_cuts.row_rounding_cuts): on random problems the screened sides hold for every plan in
the box, every cut holds for every integer plan, and the models with screen and cuts reach the optimum of
the plain model (compact MILP, state-graph MILP, column generation and the whole fast route)."""

from __future__ import annotations

import numpy as np
import pytest

from controller.colgen import solve_colgen
from controller.formulation import binding_steps, prepare
from controller.grid_rows import row_excess, row_values
from controller.highs_route import solve_model
from controller.milp_model import build
from controller.problem import ControlProblem, EwhGroup, GridLimitRow, PvControl, PvGroup, SolverOptions
from controller.result import SolveStatus
from controller.rounding_cuts import rounding_cuts, row_rounding_cuts
from controller.row_screen import heater_box, screen
from controller.solve import solve
from tests.controller.test_grid_rows_agree import random_problem

GAP = 1e-7


def head_problem(seed: int, c_sw: float | None = None) -> ControlProblem:
    """Equal heater powers, feeder-head rows (coefficient 1 per heater of the feeder), a voltage row: the
    cuts apply, eq. (1) and the rows bind at some steps only."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 9))
    g = int(rng.integers(2, 6))
    s = int(rng.integers(1, 4))
    p = 2.0
    load = rng.uniform(0, 6, n)
    ewh = []
    for _ in range(g):
        cap = float(rng.uniform(2, 8))
        ewh.append(
            EwhGroup(p, float(rng.uniform(0, cap)), cap, rng.uniform(0, 1.2, n) * (rng.random(n) < 0.6),
                     float(rng.uniform(0, 1.0)), bool(rng.integers(2)))
        )  # fmt: skip
    ctl = PvControl.ON_OFF if rng.random() < 0.3 else PvControl.RAMP
    pv = []
    for _ in range(s):
        f = rng.uniform(0, 9, n) * (rng.random(n) < 0.7)
        pv.append(PvGroup(float(f.max()), f, ctl))
    feeder = rng.integers(0, 2, g)
    pv_feeder = rng.integers(0, 2, s)
    rows = []
    for f_ in (0, 1):
        rows.append(
            GridLimitRow(
                name=f"head {f_}",
                constant=0.5 * load,
                coef_ewh_per_kw=(feeder == f_).astype(float),
                coef_pv_per_kw=-(pv_feeder == f_).astype(float),
                lower=float(rng.uniform(-7.0, -0.5)),
                upper=float(rng.uniform(2.0, 9.0)) if rng.random() < 0.7 else np.inf,
                soft=bool(rng.random() < 0.8),
                penalty_eur_per_unit_h=float(rng.choice([1.0, 100.0])),
            )
        )
    if rng.random() < 0.5:
        rows.append(
            GridLimitRow(
                name="bus voltage",
                constant=-rng.uniform(0.0, 0.004, n),
                coef_ewh_per_kw=-rng.uniform(0.0005, 0.003, g),
                coef_pv_per_kw=rng.uniform(0.001, 0.004, s),
                upper=float(rng.uniform(0.005, 0.03)),
                penalty_eur_per_unit_h=1e4,
            )
        )
    return ControlProblem(
        start_step=24 - n,
        price_eur_per_mwh=rng.uniform(-20, 120, n),
        p_load_kw=load,
        ewh_groups=tuple(ewh),
        pv_groups=tuple(pv),
        p_min_kw=float(rng.uniform(-12, -2)),
        p_max_kw=float(rng.uniform(6, 14)),
        c_sw_eur=float(rng.choice([0.0, 0.05, 0.2])) if c_sw is None else c_sw,
        dt_min=60.0,
        grid_rows=tuple(rows),
    )


def problems() -> list[tuple[str, ControlProblem]]:
    out = [(f"head{i}", head_problem(i)) for i in range(40)]
    return out + [(f"rand{i}", random_problem(i)) for i in range(200, 230)]


def total(r) -> float:
    return r.objective_eur + r.slack_penalty_eur


def random_plans(pp, rng: np.random.Generator, m: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``m`` random plans in the count-bound box with random shedding in [0, pv]."""
    bmin, bmax = heater_box(pp)
    out = []
    for _ in range(m):
        on = np.where(bmin == bmax, bmin, rng.integers(0, 2, bmin.shape)).astype(bool)
        shed = pp.pv_kw * rng.random(pp.pv_kw.shape) * (rng.random(pp.pv_kw.shape) < 0.5)
        out.append((on, shed))
    return out


@pytest.mark.parametrize(("name", "p"), problems())
def test_screened_sides_hold_for_every_plan(name: str, p: ControlProblem) -> None:
    pp = prepare(p)
    scr = screen(pp)
    rng = np.random.default_rng(len(name))
    for on, shed_any in random_plans(pp, rng, 200):
        # the sides the screen drops hold for every plan that sheds only where the screen allows (the
        # fixed shedding is exact by the optimum tests below)
        shed = np.where(scr.shed, shed_any, 0.0)
        over, under = row_excess(pp.rows, row_values(pp.rows, pp.p_ewh_kw, on, pp.pv_kw, shed))
        assert np.all(over[~scr.upper] <= 1e-9), name
        assert np.all(under[~scr.lower] <= 1e-9), name
        p_tr = pp.p_load_kw - pp.p_pv_kw + pp.p_ewh_kw @ on + shed.sum(axis=0)
        assert np.all(p_tr[~scr.tr_max] <= pp.p_max_kw + 1e-9), name
        assert np.all(p_tr[~scr.tr_min] >= pp.p_min_kw - 1e-9), name
    assert np.all(scr.tr_min <= binding_steps(pp)[1])


@pytest.mark.parametrize(("name", "p"), problems())
def test_row_cuts_hold_for_every_integer_plan(name: str, p: ControlProblem) -> None:
    pp = prepare(p)
    scr = screen(pp)
    rc = row_rounding_cuts(pp, scr.upper, scr.lower)
    rng = np.random.default_rng(len(name) + 1)
    for on, shed in random_plans(pp, rng, 200):
        if np.any(pp.pv_on_off):
            shed[pp.pv_on_off] = pp.pv_kw[pp.pv_on_off] * (shed[pp.pv_on_off] > 0)
        over, under = row_excess(pp.rows, row_values(pp.rows, pp.p_ewh_kw, on, pp.pv_kw, shed))
        for c in range(rc.size):
            r, k = rc.row[c], rc.step[c]
            e = rc.shed_coef(c, pp.rows.coef_pv_per_kw)
            slack = over[r, k] if rc.upper_side[c] else under[r, k]
            lhs = rc.coef_kw[c] * on[rc.members[r], k].sum() + e @ shed[:, k] + slack
            assert lhs >= rc.rhs[c] - 1e-9 * max(1.0, abs(rc.rhs[c])), (name, c)


def _models_optimum(pp, screened: bool, flow: bool) -> float:
    can_max, can_min = binding_steps(pp)
    scr = screen(pp) if screened else None
    kw: dict[str, object] = {}
    if scr is not None:
        cuts = rounding_cuts(pp, can_max & scr.tr_max, can_min & scr.tr_min)
        kw = dict(screen=scr, row_cuts=row_rounding_cuts(pp, scr.upper, scr.lower), cuts=cuts)
    model = build(pp, rounded=screened, flow=flow, **kw)  # type: ignore[arg-type]
    res = solve_model(model, 30.0, GAP, 1)
    if res.status == SolveStatus.INFEASIBLE:
        return np.inf
    assert res.status == SolveStatus.OPTIMAL
    return total(res)


@pytest.mark.parametrize(("name", "p"), problems())
def test_screened_models_keep_the_optimum(name: str, p: ControlProblem) -> None:
    pp = prepare(p)
    ref = _models_optimum(pp, screened=False, flow=False)
    for flow in (False, True):
        got = _models_optimum(pp, screened=True, flow=flow)
        if np.isinf(ref):
            assert np.isinf(got), name
        else:
            assert got == pytest.approx(ref, rel=1e-6, abs=1e-7), (name, flow)


@pytest.mark.parametrize(("name", "p"), problems())
def test_screened_colgen_bound_and_fast_route(name: str, p: ControlProblem) -> None:
    pp = prepare(p)
    ref = solve(p, SolverOptions(route="highs", mip_rel_gap=GAP))
    fast = solve(p, SolverOptions(route="fast", mip_rel_gap=GAP))
    assert fast.status == ref.status, name
    if ref.status != SolveStatus.OPTIMAL:
        return
    assert total(fast) == pytest.approx(total(ref), rel=2e-6, abs=1e-6), name
    scr = screen(pp)
    can_max, can_min = binding_steps(pp)
    cuts = rounding_cuts(pp, can_max & scr.tr_max, can_min & scr.tr_min)
    assert fast.schedule is not None
    one = np.ones(pp.n, dtype=bool)
    cg = solve_colgen(
        pp, one, one, [fast.schedule.ewh_on.astype(bool)], 10.0, GAP, cuts=cuts, screen=scr,
        row_cuts=row_rounding_cuts(pp, scr.upper, scr.lower),
    )  # fmt: skip
    assert cg.lower_eur <= total(ref) + 1e-6 * max(1.0, abs(total(ref))), name


def test_screen_never_sheds_without_pv() -> None:
    pp = prepare(head_problem(3, c_sw=0.1))
    assert not screen(pp).shed[pp.pv_kw <= 0.0].any()
