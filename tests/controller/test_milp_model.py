"""The bulk model's shape: columns and rows per block, integrality, and a plan's complete start vector.

The counts are worked out from the problem alone (module docstring of :mod:`controller.milp_model`), not
from the layout code. That the model solves to the optimum of the Pyomo route is checked by
``test_hand_cases.py`` (every route) and ``test_routes_agree.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from controller.flow import build_graph
from controller.formulation import Prepared, binding_steps, prepare
from controller.highs_adapter import new_solver
from controller.milp_model import MilpModel, build, start_vector
from controller.problem import ControlProblem, PvControl
from controller.rounding_cuts import rounding_cuts
from tests.controller.helpers import hourly

PRICE = [50.0, 10.0, 30.0]
PV = [([10.0, 6.0, 0.0], PvControl.RAMP), ([4.0, 8.0, 0.0], PvControl.ON_OFF)]
CASES = {
    "one heater": hourly(PRICE, [0, 0, 0], [dict(p=1.0, cap=10.0, term=1.0)]),
    "switching": hourly(PRICE, [0, 0, 0], [dict(p=1.0, cap=10.0, term=1.0)], c_sw_eur=0.1),
    "ramp and on_off pv": hourly(
        PRICE, [1, 1, 1], [dict(p=5.0, cap=5.0), dict(p=2.0, cap=4.0, on=True)], pv=PV, p_min_kw=-5.0
    ),
    # 2 kWh drawn in the first hour from an empty 1 kW tank, and 9 kWh wanted at midnight: both soft
    "soft soc": hourly(
        PRICE, [0, 0, 0], [dict(p=1.0, cap=10.0, term=9.0, draw=[2.0, 0.0, 0.0])], c_sw_eur=0.05
    ),
}


def _counts(pp: Prepared, rows_min: np.ndarray, rows_max: np.ndarray, ramp_cols: int) -> tuple[int, int]:
    """Columns and rows of the compact model without cuts."""
    gn, n = pp.g * pp.n, pp.n
    sw = 2 * gn if pp.c_sw_eur > 0 else 0
    n_min, n_max = int(rows_min.sum()), int(rows_max.sum())
    n_onoff, soft, tsoft = int(pp.pv_on_off.sum()), int(pp.soc_soft.sum()), int(pp.term_soft.sum())
    cols = 2 * gn + sw + (ramp_cols + n_onoff) * n_min + n_max + n_min + soft * n + tsoft
    rows = gn + sw // 2 + soft * n + tsoft + int((rows_min | rows_max).sum())
    return cols, rows


def _plain_and_screened(p: ControlProblem) -> list[tuple[MilpModel, int, int]]:
    """The plain model and the fast route's compact one, each with its expected columns and rows."""
    pp = prepare(p)
    n_ramp = int((~pp.pv_on_off).sum())
    every = np.ones(pp.n, dtype=bool)
    can_max, can_min = binding_steps(pp)
    cuts = rounding_cuts(pp, can_max, can_min)
    screened = build(pp, rounded=True, rows_max=can_max, rows_min=can_min, aggregate_ramp=True, cuts=cuts)
    cols, rows = _counts(pp, can_min, can_max, min(n_ramp, 1))
    return [(build(pp), *_counts(pp, every, every, n_ramp)), (screened, cols, rows + cuts.size)]


@pytest.mark.parametrize("name", CASES)
def test_columns_and_rows_per_block(name: str) -> None:
    for model, cols, rows in _plain_and_screened(CASES[name]):
        assert (model.lp.n_col, model.lp.n_row) == (cols, rows)
        assert model.layout.n_cols == cols
        lay = model.layout
        starts = [
            lay.b,
            lay.son,
            lay.soff,
            lay.x,
            lay.shed,
            lay.z,
            lay.over,
            lay.under,
            lay.short,
            lay.tshort,
        ]
        assert starts == sorted(starts) and lay.arc == lay.n_cols  # contiguous, no arcs in the compact form
        assert model.lp.a.shape == (rows, cols) and model.lp.row_lower.shape == (rows,)


@pytest.mark.parametrize("name", CASES)
def test_integer_columns_are_the_heaters_and_the_on_off_groups(name: str) -> None:
    for model, _cols, _rows in _plain_and_screened(CASES[name]):
        pp, lay = model.pp, model.layout
        assert model.lp.integer is not None
        want = np.zeros(lay.n_cols, dtype=bool)
        want[lay.b : lay.b + pp.g * pp.n] = True
        want[lay.z : lay.over] = True
        assert np.array_equal(model.lp.integer, want)
        assert np.all(model.lp.col_upper[want] == 1.0) and np.all(model.lp.col_lower[want] == 0.0)


@pytest.mark.parametrize("name", CASES)
def test_the_optimal_plan_as_start_vector_is_feasible_and_costs_the_optimum(name: str) -> None:
    for model, _cols, _rows in _plain_and_screened(CASES[name]):
        solver = new_solver(threads=1, time_limit=10.0, mip_rel_gap=0.0)
        solver.pass_model(model.lp)
        out = solver.run()
        assert out.x is not None
        on = out.x[model.layout.b : model.layout.b + model.pp.g * model.pp.n].reshape(model.pp.g, model.pp.n)
        x = start_vector(model, on)
        lp = model.lp
        act = lp.a @ x
        assert np.all(act >= lp.row_lower - 1e-9) and np.all(act <= lp.row_upper + 1e-9)
        assert np.all(x >= lp.col_lower - 1e-9) and np.all(x <= lp.col_upper + 1e-9)
        assert lp.cost @ x == pytest.approx(out.objective, abs=1e-9)


def test_the_state_graph_form_replaces_switching_and_soc_columns() -> None:
    pp = prepare(CASES["switching"])
    graph = build_graph(pp)
    model = build(pp, flow=True, graph=graph)
    lay, gn, n = model.layout, pp.g * pp.n, pp.n
    assert lay.son == lay.soff == lay.x == lay.shed  # no S_on, S_off, x
    assert lay.short == lay.tshort == lay.arc  # no soft slacks
    # B, one column per arc, over and under per step; a flow row per node at the boundaries 0 .. N-1, a B
    # link per heater and step, eq. (1) per step
    assert model.lp.n_col == gn + graph.arc_src.size + 2 * n
    assert model.lp.n_row == int((graph.node_step < n).sum()) + gn + n
    solver = new_solver(threads=1, time_limit=10.0)
    solver.pass_model(model.lp)
    assert solver.run().objective == pytest.approx(0.13, abs=1e-9)  # test_hand_cases: heat in the last hour


def test_grid_rows_are_written_in_kw_equivalents() -> None:
    """With ``scale_rows`` a voltage row (p.u.) is divided by its largest coefficient and a feeder head (kW,
    unit coefficients) is written as it is: the model equals the unscaled one with each grid row (entries
    and bounds) times its factor, and both reach the same optimum."""
    import dataclasses

    import controller.milp_model as mm
    from controller.grid_rows import has_unequal_rows
    from controller.highs_route import solve_model
    from controller.problem import GridLimitRow

    n = 3
    head = GridLimitRow(
        name="head", constant=np.zeros(n), coef_ewh_per_kw=[1.0, 1.0], coef_pv_per_kw=[-1.0, 0.0], lower=-4.0
    )
    volt = GridLimitRow(
        name="bus", constant=np.full(n, 0.001), coef_ewh_per_kw=[-2e-4, -5e-4], coef_pv_per_kw=[4e-4, 1e-4],
        upper=0.003,
    )  # fmt: skip
    p = hourly(PRICE, [1, 1, 1], [dict(p=5.0, cap=5.0), dict(p=2.0, cap=4.0, on=True)], pv=PV, p_min_kw=-5.0)
    pp = prepare(dataclasses.replace(p, grid_rows=(head, volt)))
    factor = mm.row_scale(pp.rows)
    np.testing.assert_allclose(factor, [1.0, 1.0 / 5e-4])
    assert has_unequal_rows(pp.rows)
    assert not has_unequal_rows(prepare(dataclasses.replace(p, grid_rows=(head,))).rows)

    scaled = build(pp, rounded=True, scale_rows=True)
    plain = build(pp, rounded=True)
    a_s, a_p = scaled.lp.a.tocsr(), plain.lp.a.tocsr()
    assert a_s.shape == a_p.shape
    seen = set()
    for k in range(a_s.shape[0]):
        row_s, row_p = a_s.getrow(k).toarray().ravel(), a_p.getrow(k).toarray().ravel()
        nz = row_p != 0.0
        ratio = row_s[nz] / row_p[nz]
        np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)
        f = float(ratio[0])
        assert any(np.isclose(f, factor)) or np.isclose(f, 1.0)
        for lo_s, lo_p in (
            (scaled.lp.row_lower[k], plain.lp.row_lower[k]),
            (scaled.lp.row_upper[k], plain.lp.row_upper[k]),
        ):
            assert (np.isinf(lo_s) and lo_s == lo_p) or np.isclose(lo_s, f * lo_p, rtol=1e-12, atol=0.0)
        seen.add(round(f, 6))
    assert round(1.0 / 5e-4, 6) in seen  # the voltage row is in the model, scaled
    obj = [solve_model(m, 10.0, 1e-9, 1).objective_eur for m in (scaled, plain)]
    assert obj[0] == pytest.approx(obj[1], abs=1e-9)
