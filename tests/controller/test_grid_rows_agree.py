"""The three routes reach the same optimum on random problems with 1-4 grid rows (feeder heads in kW,
voltage rises in p.u.), and their plans meet the rows up to the reported violations."""

from __future__ import annotations

import numpy as np
import pytest

from controller.problem import ControlProblem, EwhGroup, GridLimitRow, PvControl, PvGroup, SolverOptions
from controller.result import SolveStatus
from controller.solve import solve
from tests.controller.helpers import check_grid_rows, check_invariants

GAP = 1e-6


def feeder_head(
    rng: np.random.Generator, n: int, g: int, s: int, load: np.ndarray, k: int, soft_share: float
) -> GridLimitRow:
    """A head row in kW: a random subset of the groups, a share of the load, limits around the load."""
    on_ewh = rng.random(g) < 0.5
    on_pv = rng.random(s) < 0.5
    share = rng.uniform(0.2, 0.8)
    return GridLimitRow(
        name=f"feeder {k} head",
        constant=share * load,
        coef_ewh_per_kw=on_ewh.astype(float),
        coef_pv_per_kw=-on_pv.astype(float),
        lower=float(rng.uniform(-6.0, -1.0)) if rng.random() < 0.8 else -np.inf,
        upper=float(rng.uniform(2.0, 8.0)) if rng.random() < 0.8 else np.inf,
        soft=bool(rng.random() < soft_share),
        penalty_eur_per_unit_h=float(rng.choice([1.0, 100.0])),
    )


def voltage(rng: np.random.Generator, n: int, g: int, s: int, k: int, soft_share: float) -> GridLimitRow:
    """A voltage-rise row in p.u.: PV raises it, heaters lower it, sensitivities grow along the feeder."""
    bus = rng.uniform(0.2, 1.0)
    return GridLimitRow(
        name=f"bus {k} voltage",
        constant=rng.uniform(0.0, 0.01, n),
        coef_ewh_per_kw=-bus * rng.uniform(0.0005, 0.004, g),
        coef_pv_per_kw=bus * rng.uniform(0.001, 0.006, s),
        upper=float(rng.uniform(0.01, 0.04)),
        soft=bool(rng.random() < soft_share),
        penalty_eur_per_unit_h=float(rng.choice([100.0, 1e4])),
    )


def random_problem(seed: int, soft_share: float = 0.85) -> ControlProblem:
    """A small random problem with 1-4 rows, each soft with probability ``soft_share``."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    g = int(rng.integers(1, 4))
    s = int(rng.integers(0, 4))
    price = rng.uniform(-20, 120, n)
    load = rng.uniform(0, 8, n)
    ewh = []
    for _ in range(g):
        cap = float(rng.uniform(1, 8))
        ewh.append(
            EwhGroup(
                p_rated_kw=float(rng.choice([1.0, 2.0, 3.0])),
                soc_kwh=float(rng.uniform(0, cap)),
                soc_max_kwh=cap,
                draw_kwh=rng.uniform(0, 1.0, n) * (rng.random(n) < 0.6),
                soc_terminal_min_kwh=float(rng.uniform(0, 1.5)),
                on_before=bool(rng.integers(2)),
            )
        )
    ctl = PvControl.ON_OFF if rng.random() < 0.5 else PvControl.RAMP
    pv = []
    for _ in range(s):
        f = rng.uniform(0, 6, n) * (rng.random(n) < 0.7)
        pv.append(PvGroup(float(f.max()), f, ctl))
    n_rows = int(rng.integers(1, 5))
    rows = tuple(
        feeder_head(rng, n, g, s, load, k, soft_share)
        if rng.random() < 0.5
        else voltage(rng, n, g, s, k, soft_share)
        for k in range(n_rows)
    )
    return ControlProblem(
        start_step=24 - n,
        price_eur_per_mwh=price,
        p_load_kw=load,
        ewh_groups=tuple(ewh),
        pv_groups=tuple(pv),
        p_min_kw=float(rng.uniform(-10, -2)),
        p_max_kw=float(rng.uniform(6, 14)),
        c_sw_eur=float(rng.choice([0.0, 0.03, 0.2])),
        dt_min=60.0,
        grid_rows=rows,
    )


def total(r) -> float:
    return r.objective_eur + r.slack_penalty_eur


@pytest.mark.parametrize("seed", range(50))
def test_routes_agree_with_grid_rows(seed: int) -> None:
    p = random_problem(seed)
    res = {
        route: solve(p, SolverOptions(route=route, mip_rel_gap=GAP)) for route in ("fast", "highs", "pyomo")
    }
    statuses = {r.status for r in res.values()}
    assert statuses in ({SolveStatus.OPTIMAL}, {SolveStatus.INFEASIBLE}), statuses
    if statuses == {SolveStatus.INFEASIBLE}:
        return
    ref = total(res["highs"])
    for route, r in res.items():
        assert total(r) == pytest.approx(ref, rel=2 * GAP, abs=1e-6), route
        check_invariants(p, r)
        check_grid_rows(p, r)


@pytest.mark.parametrize("seed", range(100, 140))
def test_fast_equals_plain_highs_with_hard_rows(seed: int) -> None:
    # every row hard: the column-generation master softens them, its plans must not be taken as solutions
    p = random_problem(seed, soft_share=0.0)
    fast = solve(p, SolverOptions(route="fast", mip_rel_gap=GAP))
    plain = solve(p, SolverOptions(route="highs", mip_rel_gap=GAP))
    assert fast.status == plain.status
    if plain.status == SolveStatus.OPTIMAL:
        assert total(fast) == pytest.approx(total(plain), rel=2 * GAP, abs=1e-6)
        check_invariants(p, fast)
        check_grid_rows(p, fast)
        assert not [v for v in fast.violations if v.row is not None]
