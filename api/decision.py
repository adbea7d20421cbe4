"""Which schedule a control answer gives: the solver's optimum or incumbent, else a fallback.

The order: the solver's schedule if it is usable (right shapes, finite numbers); else the remainder of
the previous plan (same configuration, same day); else the safe rule. Pure functions over the solver
run's outcome; the fallback rules themselves are the controller's (:mod:`controller.fallback`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from api.schemas import DecisionSource, DiagnosticsStatus
from api.solver_runner import RunOutcome
from controller.fallback import previous_plan_remainder, safe_rule
from controller.problem import ControlProblem
from controller.result import Schedule, SolveStatus

#: The heater states of the previous plan: ``(on, start_step)``, ``on`` (G, N_prev) bool from the day's
#: step ``start_step`` [-] to midnight.
PreviousPlan = tuple[np.ndarray, int]

#: The decision sources that are fallbacks (the solver's schedule was not used).
FALLBACK_SOURCES: frozenset[DecisionSource] = frozenset({"previous_plan", "safe_rule"})

#: The answer's status for each solve status of a finished solve.
_SOLVE_STATUS: dict[SolveStatus, DiagnosticsStatus] = {
    SolveStatus.OPTIMAL: "optimal",
    SolveStatus.FEASIBLE: "feasible",
    SolveStatus.NO_SOLUTION: "no_solution",
    SolveStatus.INFEASIBLE: "infeasible",
    SolveStatus.ERROR: "error",
}


@dataclass(frozen=True)
class Decision:
    """The chosen schedule, where it came from, the answer's status and the decision's warnings."""

    schedule: Schedule
    source: DecisionSource
    status: DiagnosticsStatus
    warnings: tuple[str, ...]


def usable(problem: ControlProblem, schedule: Schedule) -> bool:
    """Whether ``schedule`` has the problem's shapes (G EWH groups, S PV groups, N steps) and finite
    values."""
    g, n, npv = len(problem.ewh_groups), problem.n_steps, len(problem.pv_groups)
    try:
        ok = (
            np.shape(schedule.ewh_on) == (g, n)
            and np.shape(schedule.pv_shed_kw) == (npv, n)
            and np.shape(schedule.soc_kwh) == (g, n + 1)
            and np.shape(schedule.p_transformer_kw) == (n,)
        )
        return bool(
            ok
            and np.all(np.isfinite(schedule.pv_shed_kw))
            and np.all(np.isfinite(schedule.soc_kwh))
            and np.all(np.isfinite(schedule.p_transformer_kw))
        )
    except (TypeError, ValueError):
        return False


def answer_status(outcome: RunOutcome | None) -> DiagnosticsStatus:
    """The answer's status: the solve status of a finished solve, ``timeout``, ``error`` or ``not_run``.

    ``not_run`` when the solver was not started or had no time left; ``error`` for an ``ok`` run
    without a result.
    """
    if outcome is None or outcome.status == "skipped":
        return "not_run"
    if outcome.status == "ok":
        return _SOLVE_STATUS[outcome.result.status] if outcome.result is not None else "error"
    return outcome.status


def fallback_warning(outcome: RunOutcome | None) -> str | None:
    """Why the solver's schedule cannot be used, or ``None`` when the solver was not started."""
    if outcome is None:
        return None
    if outcome.status == "timeout":
        return f"solver gave no answer within {outcome.time_limit_s:.3g} s"
    if outcome.status == "error":
        return "solver failed: " + (outcome.error or "unknown error")
    if outcome.status == "skipped":
        return "no time left for the solver within the deadline"
    if outcome.result is not None:
        return f"solver returned {outcome.result.status.value} without a usable schedule"
    return None


def decide(problem: ControlProblem, outcome: RunOutcome | None, prev_plan: PreviousPlan | None) -> Decision:
    """Choose the answer's schedule.

    Parameters
    ----------
    outcome : the solver run, ``None`` when it was not started.
    prev_plan : the previous plan's heater states of the same configuration and day, or ``None``.
    """
    result = outcome.result if outcome is not None else None
    if result is not None and result.schedule is not None and usable(problem, result.schedule):
        source: DecisionSource = "optimal" if result.status == SolveStatus.OPTIMAL else "incumbent"
        return Decision(result.schedule, source, answer_status(outcome), ())
    warning = fallback_warning(outcome)
    warnings = (warning,) if warning is not None else ()
    schedule = previous_plan_remainder(problem, *prev_plan) if prev_plan is not None else None
    if schedule is not None:
        return Decision(schedule, "previous_plan", answer_status(outcome), warnings)
    return Decision(safe_rule(problem), "safe_rule", answer_status(outcome), warnings)
