"""Operating modes of the controller (paper III.A, III.D) as a small policy API.

=============  ====================================================  ===========================
mode           what is solved                                        when / what is applied
=============  ====================================================  ===========================
``perfect``    the day on actual data (deterministic reference)      once at 00:00, whole day
``day_ahead``  the day on the day-ahead forecast, never updated      once at 00:00, whole day
``mpc``        to midnight from the measured SoC and the last        every full hour; the first
               applied on/off state, with the newest forecast        hour is applied
``no_dr``      spot price + switching penalty only, PV and the       once at 00:00, whole day
               transformer limits ignored (baseline)
=============  ====================================================  ===========================

The plant (or the service) asks :meth:`ModePolicy.is_solve_step` at every controller step, builds the
problem with :meth:`ModePolicy.problem_at` from the full-day problem it currently believes in, solves it
with :meth:`ModePolicy.options_at` (MIP start: the previous plan shifted by the steps applied since) and
applies :meth:`ModePolicy.steps_applied` steps. :func:`run_day` does exactly that with the plan itself
as the plant (SoC evolves as planned).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from controller.errors import ProblemValidationError, ValidationIssue
from controller.problem import MINUTES_PER_DAY, ControlProblem, EwhGroup, SolverOptions
from controller.result import SolveResult


class Mode(StrEnum):
    PERFECT = "perfect"
    DAY_AHEAD = "day_ahead"
    MPC = "mpc"
    NO_DR = "no_dr"


@dataclass(frozen=True)
class ModePolicy:
    """When to solve, what to solve and what to apply, for one mode.

    Attributes
    ----------
    mode : :class:`Mode`.
    dt_min : controller step [min].
    resolve_every_min : MPC re-solve period [min] (60: every full hour).
    """

    mode: Mode
    dt_min: float = 10.0
    resolve_every_min: float = 60.0

    @property
    def steps_per_day(self) -> int:
        return round(MINUTES_PER_DAY / self.dt_min)

    @property
    def steps_per_resolve(self) -> int:
        return round(self.resolve_every_min / self.dt_min)

    def solve_steps(self) -> tuple[int, ...]:
        """Steps of the day at which a (re)solve happens."""
        if self.mode == Mode.MPC:
            return tuple(range(0, self.steps_per_day, self.steps_per_resolve))
        return (0,)

    def is_solve_step(self, step: int) -> bool:
        """Whether a solve is due at step ``step`` of the day."""
        return step in self.solve_steps()

    def steps_applied(self, start_step: int) -> int:
        """How many steps of a plan solved at ``start_step`` are applied before the next solve."""
        if self.mode == Mode.MPC:
            return min(self.steps_per_resolve, self.steps_per_day - start_step)
        return self.steps_per_day - start_step

    def problem_at(
        self,
        day_problem: ControlProblem,
        start_step: int,
        soc_kwh: np.ndarray | None = None,
        on_before: np.ndarray | None = None,
    ) -> ControlProblem:
        """The problem to solve at ``start_step``: the full-day problem cut to the horizon to midnight.

        Parameters
        ----------
        day_problem : the day as currently forecast, ``start_step == 0`` (for ``perfect``: actual data).
        start_step : first step of the horizon.
        soc_kwh : (G,) measured SoC per group [kWh] (default: the day problem's).
        on_before : (G,) bool, last applied on/off state per group (default: the day problem's).
        """
        if day_problem.start_step != 0:
            raise ProblemValidationError(
                [ValidationIssue("day_problem.start_step", "must be 0 (a full day)")]
            )
        g = len(day_problem.ewh_groups)
        soc = None if soc_kwh is None else np.asarray(soc_kwh, dtype=float).reshape(g)
        onb = None if on_before is None else np.asarray(on_before, dtype=bool).reshape(g)
        k = int(start_step)
        ewh = tuple(
            dataclasses.replace(
                e,
                soc_kwh=float(e.soc_kwh if soc is None else min(max(soc[i], 0.0), e.soc_max_kwh)),
                on_before=bool(e.on_before if onb is None else onb[i]),
                draw_kwh=np.asarray(e.draw_kwh, dtype=float)[k:],
            )
            for i, e in enumerate(day_problem.ewh_groups)
        )
        pv = tuple(
            dataclasses.replace(
                v,
                p_forecast_kw=np.asarray(v.p_forecast_kw, dtype=float)[k:],
                p_peak_kw=None if v.p_peak_kw is None else np.asarray(v.p_peak_kw, dtype=float)[k:],
            )
            for v in day_problem.pv_groups
        )
        rows = tuple(
            dataclasses.replace(r, constant=np.asarray(r.constant, dtype=float)[k:])
            for r in day_problem.grid_rows
        )
        return dataclasses.replace(
            day_problem,
            start_step=k,
            grid_rows=rows,
            price_eur_per_mwh=np.asarray(day_problem.price_eur_per_mwh, dtype=float)[k:],
            p_load_kw=np.asarray(day_problem.p_load_kw, dtype=float)[k:],
            ewh_groups=ewh,
            pv_groups=pv,
            ignore_grid=day_problem.ignore_grid or self.mode == Mode.NO_DR,
            uncertainty=None if day_problem.uncertainty is None else day_problem.uncertainty.cut(k),
        )

    def options_at(
        self, base: SolverOptions, previous: SolveResult | None, shift_steps: int
    ) -> SolverOptions:
        """Solver options with the MIP start taken from the previous plan shifted by ``shift_steps``."""
        start = shift_plan(previous, shift_steps)
        return dataclasses.replace(base, mip_start_ewh_on=start)


def shift_plan(previous: SolveResult | None, shift_steps: int) -> np.ndarray | None:
    """The previous plan's on/off states from ``shift_steps`` on, (G, N - shift_steps), or ``None``."""
    if previous is None or previous.schedule is None:
        return None
    on = np.asarray(previous.schedule.ewh_on, dtype=float)
    if shift_steps >= on.shape[1]:
        return None
    return on[:, shift_steps:]


def planned_state(result: SolveResult, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """SoC [kWh] and on/off state after applying the first ``n_steps`` of a plan, ((G,), (G,))."""
    if result.schedule is None:
        raise ValueError("result has no schedule")
    sch = result.schedule
    return np.asarray(sch.soc_kwh[:, n_steps], dtype=float), np.asarray(
        sch.ewh_on[:, n_steps - 1], dtype=bool
    )


@dataclass(frozen=True)
class DayRun:
    """Outcome of :func:`run_day`.

    Attributes
    ----------
    results : one solve result per solve step.
    starts : the solve steps.
    ewh_on : (G, N_day) applied on/off plan.
    soc_kwh : (G, N_day + 1) SoC under the applied plan [kWh].
    """

    results: tuple[SolveResult, ...]
    starts: tuple[int, ...]
    ewh_on: np.ndarray
    soc_kwh: np.ndarray


def run_day(
    policy: ModePolicy,
    day_problem_at: Callable[[int], ControlProblem],
    options: SolverOptions | None = None,
    solver: Callable[[ControlProblem, SolverOptions], SolveResult] | None = None,
) -> DayRun:
    """Run one day of a mode with the plan itself as the plant.

    Parameters
    ----------
    policy : the mode.
    day_problem_at : full-day problem as known at a given step (forecast issued then), start_step 0; its
        EWH SoC and on_before are used at step 0 only.
    options : base solver options.
    solver : the solve function (default :func:`controller.solve.solve`).
    """
    solver_fn: Callable[[ControlProblem, SolverOptions], SolveResult]
    if solver is None:
        from controller.solve import solve as solver_fn
    else:
        solver_fn = solver
    base = SolverOptions() if options is None else options
    starts = policy.solve_steps()
    day0 = day_problem_at(0)
    g = len(day0.ewh_groups)
    n_day = policy.steps_per_day
    soc = np.array([e.soc_kwh for e in day0.ewh_groups], dtype=float)
    onb = np.array([e.on_before for e in day0.ewh_groups], dtype=bool)
    applied = np.zeros((g, n_day), dtype=bool)
    soc_traj = np.zeros((g, n_day + 1))
    soc_traj[:, 0] = soc
    results: list[SolveResult] = []
    prev: SolveResult | None = None
    prev_start = 0
    for start in starts:
        day = day0 if start == 0 else day_problem_at(start)
        prob = policy.problem_at(day, start, soc, onb)
        opts = policy.options_at(base, prev, start - prev_start) if prev is not None else base
        res = solver_fn(prob, opts)
        results.append(res)
        n_apply = policy.steps_applied(start)
        if res.schedule is None:
            # no plan: hold the last state (the service's fallback decides in production)
            plan = np.repeat(onb[:, None], n_apply, axis=1)
            draw = np.array([np.asarray(e.draw_kwh)[:n_apply] for e in prob.ewh_groups])
            e_step = np.array([e.p_rated_kw for e in prob.ewh_groups]) * prob.dt_h
            soc_seg = soc[:, None] + np.cumsum(plan * e_step[:, None] - draw, axis=1)
        else:
            plan = res.schedule.ewh_on[:, :n_apply]
            soc_seg = res.schedule.soc_kwh[:, 1 : n_apply + 1]
        applied[:, start : start + n_apply] = plan
        soc_traj[:, start + 1 : start + n_apply + 1] = soc_seg
        soc = soc_seg[:, -1].copy()
        onb = plan[:, -1].copy()
        prev, prev_start = res, start
    return DayRun(tuple(results), tuple(starts), applied, soc_traj)


__all__ = ["DayRun", "EwhGroup", "Mode", "ModePolicy", "planned_state", "run_day", "shift_plan"]
