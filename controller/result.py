"""Outputs of one controller solve: a typed status and the schedule.

Infeasible or timed-out is a status, never an exception (linopy-style ``Status``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np


class SolveStatus(StrEnum):
    OPTIMAL = "optimal"  #: proven optimal within the requested gap
    FEASIBLE = "feasible"  #: time limit hit, best incumbent returned (see ``mip_gap``)
    NO_SOLUTION = "no_solution"  #: time limit hit without any incumbent
    INFEASIBLE = "infeasible"  #: cannot happen with the soft slacks, reported if the solver says so
    ERROR = "error"  #: solver failure


@dataclass(frozen=True)
class Schedule:
    """The plan over the horizon.

    Attributes
    ----------
    ewh_on : (G, N) bool, B[i, k].
    switch_on, switch_off : (G, N) bool, S_on / S_off of eq. (7).
    pv_shed_kw : (S, N) shed PV power per group and step [kW].
    soc_kwh : (G, N+1) SoC at the start of each step and at the end of the horizon [kWh].
    p_transformer_kw : (N,) planned transformer power P_load - P_PV + shed + EWH [kW], with P_PV the PV
        that eq. (1) is planned against (the step's peak where a group has one and the backflow limit can
        bind at it, :mod:`controller.pv_peak`; else the forecast mean).
    grid_row_values : (R, N) planned value of every grid row of the problem
        (:class:`~controller.problem.GridLimitRow`) [row unit], likewise with the PV term at the peak
        where it applies; (0, N) without rows.
    """

    ewh_on: np.ndarray
    switch_on: np.ndarray
    switch_off: np.ndarray
    pv_shed_kw: np.ndarray
    soc_kwh: np.ndarray
    p_transformer_kw: np.ndarray
    grid_row_values: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


@dataclass(frozen=True)
class LimitViolation:
    """A soft limit the optimum had to break (the problem as stated was infeasible).

    Attributes
    ----------
    limit : ``"p_max_kw"``, ``"p_min_kw"``, ``"soc_min_kwh"``, ``"soc_terminal_min_kwh"``, or
        ``"grid_row_upper"`` / ``"grid_row_lower"`` for a grid row.
    group : EWH group index for SoC limits, ``None`` otherwise.
    max_violation : largest violation [kW, kWh, or the grid row's unit].
    total : summed violation [kWh; row unit x h for a grid row] (integrated over the steps).
    steps : indices of the violating steps.
    row : index into ``ControlProblem.grid_rows`` for a grid row, ``None`` otherwise.
    """

    limit: str
    group: int | None
    max_violation: float
    total: float
    steps: tuple[int, ...]
    row: int | None = None


@dataclass(frozen=True)
class SolveResult:
    """Typed outcome of one solve.

    Attributes
    ----------
    status, termination : :class:`SolveStatus` and the solver's own wording.
    objective_eur : eq. (1) objective (spot + shed + switching), without slack penalties [EUR].
    spot_cost_eur, shed_cost_eur, switching_cost_eur, slack_penalty_eur : parts of the objective [EUR].
    mip_gap : proven relative gap (0 when proven optimal) [-].
    solve_seconds : wall-clock time of build + solve [s].
    route : which solver route produced it.
    schedule : the plan, ``None`` only for NO_SOLUTION / ERROR.
    violations : soft limits that had to be broken (empty when the problem was feasible as stated).
    objective_bound_eur : proven lower bound on objective + slack penalties [EUR] (NaN when not known).
    """

    status: SolveStatus
    termination: str
    objective_eur: float
    spot_cost_eur: float
    shed_cost_eur: float
    switching_cost_eur: float
    slack_penalty_eur: float
    mip_gap: float
    solve_seconds: float
    route: str
    schedule: Schedule | None
    violations: tuple[LimitViolation, ...] = ()
    objective_bound_eur: float = math.nan

    @property
    def has_solution(self) -> bool:
        return self.schedule is not None

    @property
    def grid_row_values(self) -> np.ndarray | None:
        """(R, N) planned value of every grid row [row unit], ``None`` without schedule."""
        return None if self.schedule is None else self.schedule.grid_row_values
