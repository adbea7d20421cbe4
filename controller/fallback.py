"""Safe rules for an hour the optimiser could not answer in time (pure numpy, no I/O).

Two fallbacks, in the order the service uses them after the solver's best incumbent:

1. :func:`previous_plan_remainder`: the rest of the previous plan's heater states, shifted to the new
   start step, made safe again (a heater that would overflow is switched off, one that would run short of
   the energy still needed today is switched on) and with PV curtailment recomputed on the new forecasts;
2. :func:`safe_rule`: heaters by SoC need (keep one hour of draw in store, heat when the day's remaining
   need can only just be met, soak up PV surplus that would break ``p_min_kw`` while there is room), PV
   curtailed to respect ``p_min_kw`` (ramp groups continuously, on/off groups switched off whole).

Both return a :class:`controller.result.Schedule` over the problem's horizon; :func:`schedule_costs` prices
any schedule with the objective of eq. (1) so fallbacks report the same diagnostics as the solver.

Grid rows (:class:`~controller.problem.GridLimitRow`): the rules steer by the transformer limits only; they
do not enforce the rows. Each schedule carries the rows' planned values (``Schedule.grid_row_values``),
and :func:`grid_row_violations` lists where they break a row, so a caller can see what a fallback does not
guarantee. Neither rule guarantees the transformer limits either (a heater that must run still runs).
"""

from __future__ import annotations

import numpy as np

from controller.grid_rows import RowArrays, row_values, row_violations, stack_rows
from controller.problem import ControlProblem, PvControl
from controller.pv_peak import pv_spike_kw, rows_at_peak, transformer_spike_kw
from controller.result import LimitViolation, Schedule

#: Look-ahead of the SoC reserve of the safe rule [steps] (one hour at 10 minutes).
RESERVE_STEPS = 6
_EPS = 1e-9


def _arrays(p: ControlProblem) -> dict[str, np.ndarray]:
    n = p.n_steps
    g = len(p.ewh_groups)
    s = len(p.pv_groups)
    return {
        "load": np.asarray(p.p_load_kw, dtype=float).reshape(n),
        "pv": np.asarray([g_.p_forecast_kw for g_ in p.pv_groups], dtype=float).reshape(s, n),
        "draw": np.asarray([g_.draw_kwh for g_ in p.ewh_groups], dtype=float).reshape(g, n),
        "p_ewh": np.asarray([g_.p_rated_kw for g_ in p.ewh_groups], dtype=float).reshape(g),
        "soc0": np.asarray([g_.soc_kwh for g_ in p.ewh_groups], dtype=float).reshape(g),
        "soc_max": np.asarray([g_.soc_max_kwh for g_ in p.ewh_groups], dtype=float).reshape(g),
        "soc_end": np.asarray([g_.soc_terminal_min_kwh for g_ in p.ewh_groups], dtype=float).reshape(g),
        "on_before": np.asarray([g_.on_before for g_ in p.ewh_groups], dtype=bool).reshape(g),
        "ramp": np.asarray([g_.control == PvControl.RAMP for g_ in p.pv_groups], dtype=bool).reshape(s),
    }


def _rows(p: ControlProblem, a: dict[str, np.ndarray]) -> RowArrays:
    """The problem's grid rows stacked, their PV term at the peak where given (as the solver plans them)."""
    rows = stack_rows(() if p.ignore_grid else p.grid_rows, a["p_ewh"].shape[0], a["pv"].shape[0], p.n_steps)
    return rows if p.ignore_grid else rows_at_peak(rows, a["p_ewh"], a["pv"], pv_spike_kw(p))


def _transformer_spike(p: ControlProblem, a: dict[str, np.ndarray]) -> np.ndarray:
    """(N,) summed PV spike that eq. (1) is planned against [kW] (zeros without a peak or grid)."""
    spike = None if p.ignore_grid else pv_spike_kw(p)
    if spike is None:
        return np.zeros(p.n_steps)
    return transformer_spike_kw(a["load"], a["pv"], spike, float(p.p_min_kw))


def curtail_pv(p_net_kw: float, pv_kw: np.ndarray, ramp: np.ndarray, p_min_kw: float) -> np.ndarray:
    """PV shed per group [kW] so that ``p_net_kw + shed >= p_min_kw`` where PV allows.

    Parameters
    ----------
    p_net_kw : transformer power without shedding (load - PV + EWH) [kW].
    pv_kw : available PV power per group, shape (S,) [kW].
    ramp : True for continuously curtailable groups, shape (S,).
    p_min_kw : backflow limit [kW].

    Returns
    -------
    Shed power per group, shape (S,) [kW]: on/off groups shed all or nothing (largest first, only when the
    ramp groups cannot cover the deficit), ramp groups share the rest in proportion to their output.
    """
    shed = np.zeros_like(pv_kw, dtype=float)
    deficit = p_min_kw - p_net_kw
    if deficit <= _EPS or pv_kw.size == 0:
        return shed
    ramp_avail = float(pv_kw[ramp].sum())
    need_off = deficit - ramp_avail
    if need_off > _EPS:
        for s in np.argsort(-pv_kw):
            if need_off <= _EPS:
                break
            if ramp[s] or pv_kw[s] <= 0.0:
                continue
            shed[s] = pv_kw[s]
            need_off -= pv_kw[s]
    rest = deficit - float(shed.sum())
    if rest > _EPS and ramp_avail > 0.0:
        share = min(1.0, rest / ramp_avail)
        shed[ramp] = pv_kw[ramp] * share
    return shed


def _simulate(
    p: ControlProblem, a: dict[str, np.ndarray], planned_on: np.ndarray | None, absorb_surplus: bool
) -> Schedule:
    """Step through the horizon, deciding heater states (from ``planned_on`` or the SoC rule) and PV shed."""
    n = p.n_steps
    g = a["p_ewh"].shape[0]
    s = a["pv"].shape[0]
    dt_h = p.dt_h
    e_step = a["p_ewh"] * dt_h
    draw = a["draw"]
    remaining_draw = np.cumsum(draw[:, ::-1], axis=1)[:, ::-1]  # draw from step k to the end
    on = np.zeros((g, n), dtype=bool)
    shed = np.zeros((s, n), dtype=float)
    soc = np.zeros((g, n + 1), dtype=float)
    soc[:, 0] = np.clip(a["soc0"], 0.0, a["soc_max"])
    p_tr = np.zeros(n, dtype=float)
    # look-ahead quantities that do not depend on the decisions, for every step at once
    csum = np.concatenate([np.zeros((g, 1)), np.cumsum(draw, axis=1)], axis=1)
    idx = np.arange(n)
    reserve_all = csum[:, np.minimum(idx + RESERVE_STEPS, n)] - csum[:, idx]
    reserve_all[:, idx + RESERVE_STEPS >= n] += a["soc_end"][:, None]
    reserve_all = np.minimum(reserve_all, a["soc_max"][:, None])
    steps_left_e = (n - 1 - idx)[None, :] * e_step[:, None]  # heat still possible after step k
    # transformer power without EWH and shedding, at the PV eq. (1) is planned against
    p_base = a["load"] - a["pv"].sum(axis=0) - _transformer_spike(p, a)
    pv_t = a["pv"].T
    grid = not p.ignore_grid
    for k in range(n):
        sk = soc[:, k]
        must_run = remaining_draw[:, k] + a["soc_end"] - sk > steps_left_e[:, k] + _EPS
        room = sk + e_step - draw[:, k] <= a["soc_max"] + _EPS
        want = planned_on[:, k].copy() if planned_on is not None else sk < reserve_all[:, k] - _EPS
        want = (want | must_run) & room
        p_net = float(p_base[k] + a["p_ewh"] @ want)
        if grid:
            if absorb_surplus and p_net < p.p_min_kw:
                for i in np.argsort(sk / np.maximum(a["soc_max"], _EPS)):
                    if p_net >= p.p_min_kw:
                        break
                    if not want[i] and room[i]:
                        want[i] = True
                        p_net += float(a["p_ewh"][i])
            if p_net > p.p_max_kw:
                optional = want & ~must_run & (sk >= reserve_all[:, k])
                for i in np.argsort(-sk):
                    if p_net <= p.p_max_kw:
                        break
                    if optional[i]:
                        want[i] = False
                        p_net -= float(a["p_ewh"][i])
            if p_net < p.p_min_kw - _EPS:
                shed[:, k] = curtail_pv(p_net, pv_t[k], a["ramp"], p.p_min_kw)
        on[:, k] = want
        p_tr[k] = p_net + float(shed[:, k].sum())
        nxt = sk + e_step * want - draw[:, k]
        soc[:, k + 1] = np.minimum(np.maximum(nxt, 0.0), a["soc_max"])
    prev = np.concatenate([a["on_before"][:, None], on[:, :-1]], axis=1)
    rows = _rows(p, a)
    return Schedule(
        ewh_on=on,
        switch_on=on & ~prev,
        switch_off=~on & prev,
        pv_shed_kw=shed,
        soc_kwh=soc,
        p_transformer_kw=p_tr,
        grid_row_values=row_values(rows, a["p_ewh"], on, a["pv"], shed),
    )


def safe_rule(problem: ControlProblem) -> Schedule:
    """The last-resort schedule: heaters by SoC need, PV curtailed to respect ``p_min_kw``.

    Parameters
    ----------
    problem : the (validated) control problem of the hour.

    Returns
    -------
    A :class:`Schedule` over the whole horizon.
    """
    return _simulate(problem, _arrays(problem), planned_on=None, absorb_surplus=True)


def previous_plan_remainder(
    problem: ControlProblem, prev_ewh_on: np.ndarray, prev_start_step: int
) -> Schedule | None:
    """The rest of a previous plan, applied from ``problem.start_step`` and made safe.

    Parameters
    ----------
    problem : the control problem of the hour.
    prev_ewh_on : heater states of the previous plan, shape (G, M), step 0 = ``prev_start_step``.
    prev_start_step : step of the day at which the previous plan starts.

    Returns
    -------
    The schedule, or ``None`` when the previous plan does not cover this horizon (other day, other groups).
    """
    on = np.asarray(prev_ewh_on, dtype=bool)
    g = len(problem.ewh_groups)
    offset = problem.start_step - int(prev_start_step)
    if on.ndim != 2 or on.shape[0] != g or offset < 0 or on.shape[1] - offset != problem.n_steps:
        return None
    return _simulate(problem, _arrays(problem), planned_on=on[:, offset:], absorb_surplus=False)


def grid_row_violations(problem: ControlProblem, schedule: Schedule) -> tuple[LimitViolation, ...]:
    """Where ``schedule`` breaks a grid row of ``problem`` (hard or soft), as the solver reports it.

    Returns
    -------
    One :class:`LimitViolation` per row and broken side (``"grid_row_upper"`` / ``"grid_row_lower"``, with
    ``row`` set; ``max_violation`` [row unit], ``total`` [row unit x h]); empty when every row holds
    within 1e-6, or with ``ignore_grid``.
    """
    if problem.ignore_grid or not problem.grid_rows:
        return ()
    a = _arrays(problem)
    rows = _rows(problem, a)
    values = row_values(rows, a["p_ewh"], schedule.ewh_on, a["pv"], schedule.pv_shed_kw)
    return row_violations(rows, values, problem.dt_h)


def schedule_costs(problem: ControlProblem, schedule: Schedule) -> dict[str, float]:
    """Objective parts of eq. (1) for any schedule [EUR]: spot, shed, switching and their sum."""
    a = _arrays(problem)
    dt_h = problem.dt_h
    e_ewh_kwh = (a["p_ewh"][:, None] * schedule.ewh_on).sum(axis=0) * dt_h
    spot = float((np.asarray(problem.price_eur_per_mwh, dtype=float) / 1000.0 * e_ewh_kwh).sum())
    shed = float(problem.c_shed_eur_per_kwh * schedule.pv_shed_kw.sum() * dt_h)
    sw = float(problem.c_sw_eur * (schedule.switch_on.sum() + schedule.switch_off.sum()))
    return {
        "spot_cost_eur": spot,
        "shed_cost_eur": shed,
        "switching_cost_eur": sw,
        "objective_eur": spot + shed + sw,
    }
