"""Builders of small controller problems for the tests."""

from __future__ import annotations

import numpy as np

from controller.problem import ControlProblem, EwhGroup, PvControl, PvGroup
from controller.result import SolveResult

TOL = 1e-6


def hourly(
    price: list[float],
    load: list[float],
    ewh: list[dict],
    pv: list[tuple[list[float], PvControl]] | None = None,
    p_min_kw: float = -100.0,
    p_max_kw: float = 100.0,
    c_sw_eur: float = 0.0,
    ignore_grid: bool = False,
) -> ControlProblem:
    """A problem with 1-h steps ending at midnight (N = len(price))."""
    n = len(price)
    groups = tuple(
        EwhGroup(
            p_rated_kw=e["p"],
            soc_kwh=e.get("soc", 0.0),
            soc_max_kwh=e["cap"],
            draw_kwh=np.asarray(e.get("draw", [0.0] * n), dtype=float),
            soc_terminal_min_kwh=e.get("term", 0.0),
            on_before=e.get("on", False),
        )
        for e in ewh
    )
    pvs = tuple(PvGroup(max(f), np.asarray(f, dtype=float), c) for f, c in (pv or []))
    return ControlProblem(
        start_step=24 - n,
        price_eur_per_mwh=np.asarray(price, dtype=float),
        p_load_kw=np.asarray(load, dtype=float),
        ewh_groups=groups,
        pv_groups=pvs,
        p_min_kw=p_min_kw,
        p_max_kw=p_max_kw,
        c_sw_eur=c_sw_eur,
        dt_min=60.0,
        ignore_grid=ignore_grid,
    )


def check_invariants(p: ControlProblem, r: SolveResult) -> None:
    """Every solution: limits (up to reported violations), SoC bounds, terminal SoC, eq. (7), shed <= PV."""
    sch = r.schedule
    assert sch is not None
    n, g = p.n_steps, len(p.ewh_groups)
    on = sch.ewh_on.astype(int)
    assert on.shape == (g, n)
    prev = np.concatenate([np.array([[int(e.on_before)] for e in p.ewh_groups]), on[:, :-1]], axis=1)
    assert np.array_equal(on, prev + sch.switch_on.astype(int) - sch.switch_off.astype(int))
    assert not np.any(sch.switch_on & sch.switch_off)
    violated = {(v.limit, v.group) for v in r.violations}
    for i, e in enumerate(p.ewh_groups):
        soc = sch.soc_kwh[i]
        assert abs(soc[0] - e.soc_kwh) < TOL
        step = e.p_rated_kw * p.dt_h * on[i] - np.asarray(e.draw_kwh)
        assert np.allclose(np.diff(soc), step, atol=TOL)
        assert np.all(soc <= e.soc_max_kwh + TOL)
        if ("soc_min_kwh", i) not in violated:
            assert np.all(soc >= -TOL)
        if ("soc_terminal_min_kwh", i) not in violated:
            assert soc[-1] >= e.soc_terminal_min_kwh - TOL
    if not p.ignore_grid:
        for s, v in enumerate(p.pv_groups):
            shed = sch.pv_shed_kw[s]
            assert np.all(shed >= -TOL) and np.all(shed <= np.asarray(v.p_forecast_kw) + TOL)
            if v.control == PvControl.ON_OFF:
                f = np.asarray(v.p_forecast_kw)
                assert np.all((np.abs(shed) < TOL) | (np.abs(shed - f) < TOL))
        ptr = sch.p_transformer_kw
        if ("p_max_kw", None) not in violated:
            assert np.all(ptr <= p.p_max_kw + 1e-5)
        if ("p_min_kw", None) not in violated:
            assert np.all(ptr >= p.p_min_kw - 1e-5)


def check_grid_rows(p: ControlProblem, r: SolveResult) -> None:
    """The reported row values, recomputed here term by term, lie within the limits unless reported broken."""
    sch = r.schedule
    assert sch is not None
    rows = () if p.ignore_grid else p.grid_rows
    assert sch.grid_row_values.shape == (len(rows), p.n_steps)
    broken = {(v.limit, v.row) for v in r.violations}
    for i, row in enumerate(rows):
        value = np.array(row.constant, dtype=float)
        for g, e in enumerate(p.ewh_groups):
            value = value + row.coef_ewh_per_kw[g] * e.p_rated_kw * sch.ewh_on[g]
        for s, v in enumerate(p.pv_groups):
            value = value + row.coef_pv_per_kw[s] * (np.asarray(v.p_forecast_kw) - sch.pv_shed_kw[s])
        assert np.allclose(sch.grid_row_values[i], value, atol=1e-9)
        if ("grid_row_upper", i) not in broken:
            assert np.all(value <= row.upper + 1e-5)
        if ("grid_row_lower", i) not in broken:
            assert np.all(value >= row.lower - 1e-5)
