"""A chosen schedule as the API's answer: commands for the hour, the plan to midnight, diagnostics.

Every number goes out rounded to 6 decimals (the API's resolution); non-finite solver figures go out as
``null``. Pure functions: the caller supplies the answer's id and creation time.
"""

from __future__ import annotations

import datetime as dt

import numpy as np

from api import schemas as s
from api.decision import FALLBACK_SOURCES, Decision
from api.solver_runner import RunOutcome
from controller.fallback import schedule_costs
from controller.problem import ControlProblem
from controller.result import Schedule, SolveResult

#: Shed power above which a PV group counts as curtailed in a step [kW].
SHED_EPS_KW = 1e-6

#: Longest ``termination`` text passed on from the solver [characters].
_TERMINATION_MAX_CHARS = 200


def round6(x: float) -> float:
    """``x`` rounded to 6 decimals (the API's resolution)."""
    return round(float(x), 6)


def round6_list(a: np.ndarray) -> list[float]:
    """``a`` rounded to 6 decimals as a list of floats (the API's resolution)."""
    return np.round(np.asarray(a, dtype=float), 6).tolist()


def _finite6(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else round6(x)


def diagnostics(
    problem: ControlProblem,
    decision: Decision,
    outcome: RunOutcome | None,
    deadline_s: float,
    warnings: list[str],
    ewh_group_ids: list[str],
) -> s.Diagnostics:
    """How the answer was produced.

    Costs, gap and limit violations come from the solver for ``optimal`` / ``incumbent`` answers and
    are recomputed from the schedule for the fallbacks (no slack penalty, no gap).

    Parameters
    ----------
    outcome : the solver run (``None`` when it was not started).
    deadline_s : the request's answer deadline [s].
    warnings : every warning of the answer, in order.
    ewh_group_ids : the feeder's EWH group ids, (G,), to name the groups of SoC violations.
    """
    result = outcome.result if outcome is not None else None
    violations: list[s.Violation] = []
    if result is not None and decision.source not in FALLBACK_SOURCES:
        parts = {
            "objective_eur": _finite6(result.objective_eur),
            "spot_cost_eur": _finite6(result.spot_cost_eur),
            "shed_cost_eur": _finite6(result.shed_cost_eur),
            "switching_cost_eur": _finite6(result.switching_cost_eur),
            "slack_penalty_eur": _finite6(result.slack_penalty_eur),
        }
        gap = _finite6(result.mip_gap)
        violations = _violations(result, ewh_group_ids)
    else:
        parts = {k: round6(v) for k, v in schedule_costs(problem, decision.schedule).items()}
        parts["slack_penalty_eur"] = None
        gap = None
    return s.Diagnostics(
        status=decision.status,
        decision_source=decision.source,
        fallback_used=decision.source in FALLBACK_SOURCES,
        termination=(result.termination if result is not None else decision.status)[:_TERMINATION_MAX_CHARS],
        route=(result.route if result is not None else decision.source),
        mip_gap=gap,
        solve_time_s=round6(outcome.elapsed_s if outcome is not None else 0.0),
        solver_time_limit_s=round6(outcome.time_limit_s if outcome is not None else 0.0),
        deadline_s=deadline_s,
        violations=violations,
        warnings=warnings,
        **parts,
    )


def _violations(result: SolveResult, ewh_group_ids: list[str]) -> list[s.Violation]:
    """The solver's finite limit violations, SoC ones named by their group id."""
    ids = ewh_group_ids
    return [
        s.Violation(
            limit=v.limit,
            group_id=ids[v.group] if v.group is not None and 0 <= v.group < len(ids) else None,
            max_violation=round6(v.max_violation),
            total=round6(v.total),
            steps=[int(k) for k in v.steps],
        )
        for v in result.violations
        if np.isfinite(v.max_violation) and np.isfinite(v.total)
    ]


def control_response(
    *,
    feeder_id: str,
    interval_start: dt.datetime,
    cfg: s.FeederConfig,
    problem: ControlProblem,
    schedule: Schedule,
    diag: s.Diagnostics,
    control_request_id: str,
    created_at: dt.datetime,
    pv_shed_mode: s.PvShedMode = "planned",
) -> s.ControlResponse:
    """The answer: the first hour's commands and the plan to midnight of ``schedule``.

    Parameters
    ----------
    interval_start : the request's start of the hour (aware, as the request gave it).
    schedule : the chosen schedule over the problem's N steps.
    created_at : the answer's creation time (aware).
    pv_shed_mode : ``"planned"``: the PV commands carry the schedule's shed; ``"realtime"``: they curtail
        nothing (the plant's real-time guard sheds), the plan keeps the schedule's shed as its expectation.
    """
    n = problem.n_steps
    h = min(s.STEPS_PER_HOUR, n)
    on = np.asarray(schedule.ewh_on, dtype=bool)
    shed = np.asarray(schedule.pv_shed_kw, dtype=float)
    ewh_plans, ewh_cmds, pv_plans, pv_cmds = [], [], [], []
    for j, g in enumerate(cfg.ewh_groups):
        ewh_plans.append(
            s.EwhPlan(
                group_id=g.group_id,
                on_before=problem.ewh_groups[j].on_before,
                on=on[j].tolist(),
                soc_kwh=round6_list(schedule.soc_kwh[j]),
            )
        )
        ewh_cmds.append(s.EwhCommand(group_id=g.group_id, on=on[j, :h].tolist()))
    for j, pg in enumerate(cfg.pv_groups):
        fc = np.asarray(problem.pv_groups[j].p_forecast_kw, dtype=float)
        peak = problem.pv_groups[j].p_peak_kw
        sh = np.clip(shed[j], 0.0, fc)
        curtailed = (sh > SHED_EPS_KW) & (pv_shed_mode == "planned")
        if pg.control == "ramp":
            # the power limit that holds the plan at the PV it was planned against (the peak where given)
            left = round6_list((fc if peak is None else np.asarray(peak, dtype=float)) - sh)
            setpoint = [x if c else None for x, c in zip(left, curtailed.tolist(), strict=True)]
            off = [False] * n
        else:
            setpoint = [0.0 if c else None for c in curtailed.tolist()]
            off = curtailed.tolist()
        pv_plans.append(
            s.PvPlan(group_id=pg.group_id, control=pg.control, shed_kw=round6_list(sh), setpoint_kw=setpoint)
        )
        pv_cmds.append(
            s.PvCommand(group_id=pg.group_id, control=pg.control, setpoint_kw=setpoint[:h], off=off[:h])
        )
    plan = s.PlanPublic(
        feeder_id=feeder_id,
        control_request_id=control_request_id,
        interval_period=s.IntervalPeriod(start=interval_start, duration=s.iso_duration(n * s.STEP_MIN)),
        start_step=problem.start_step,
        n_steps=n,
        ewh=ewh_plans,
        pv=pv_plans,
        p_transformer_kw=round6_list(schedule.p_transformer_kw),
        grid_limits=grid_limit_plans(problem, schedule),
        pv_shed_mode=pv_shed_mode,
    )
    commands = s.CommandSet(
        interval_period=s.IntervalPeriod(start=interval_start, duration=s.iso_duration(h * s.STEP_MIN)),
        ewh=ewh_cmds,
        pv=pv_cmds,
    )
    return s.ControlResponse(
        control_request_id=control_request_id,
        feeder_id=feeder_id,
        interval_start=interval_start,
        created_at=created_at,
        commands=commands,
        plan=plan,
        diagnostics=diag,
    )


def grid_limit_plans(problem: ControlProblem, schedule: Schedule) -> list[s.GridLimitPlan]:
    """Every grid row of ``problem`` with its planned value per step (``schedule.grid_row_values``,
    (R, N))."""
    values = np.asarray(schedule.grid_row_values, dtype=float)
    if problem.ignore_grid or not problem.grid_rows or values.shape[0] != len(problem.grid_rows):
        return []
    return [
        s.GridLimitPlan(
            name=row.name,
            lower=float(row.lower) if np.isfinite(row.lower) else None,
            upper=float(row.upper) if np.isfinite(row.upper) else None,
            value=round6_list(values[r]),
        )
        for r, row in enumerate(problem.grid_rows)
    ]
