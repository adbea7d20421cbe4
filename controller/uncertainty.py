"""Uncertainty-aware planning: what the controller does with a PV forecast's spread.

A deterministic solve plans against the point forecast (the step means, ``PvGroup.p_forecast_kw``).
:class:`Uncertainty` adds what the forecaster knows of its errors, per PV group and step: ``K`` scenarios
of the available PV (drawn from the forecast error model, correlated in time as it makes them) and an
upper bound (the error model's worst over-production). Three modes use them:

* ``chance``: eq. (1)'s backflow side and the grid rows are planned against the ``level`` quantile of the
  scenarios at each step (never below the point forecast), so each step's limit holds with probability
  ``level`` under the error model; the energy terms keep the point forecast. Built on the peak mechanism
  of :mod:`controller.pv_peak`: the quantile's excess over the mean is a spike.
* ``robust``: the same against the upper bound, the worst case within the error model's bounds.
* ``scenario``: the lowest expected cost over the scenarios (:mod:`controller.scenario_route`): by
  default one heater plan for the horizon, chosen among candidate plans, with the PV shed per scenario
  (``recourse="shed"``); with ``recourse="full"`` one copy of eq. (1)-(7) per scenario whose decisions of
  the first ``shared_steps`` steps (the steps applied before the next re-solve) are the same in every copy
  (non-anticipative), the later ones per scenario.

Pure numpy; :func:`controller.solve.solve` dispatches on ``ControlProblem.uncertainty``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from controller.errors import ValidationIssue


class UncertaintyMode(StrEnum):
    DETERMINISTIC = "deterministic"  #: plan on the point forecast (no use of the spread)
    SCENARIO = "scenario"  #: expected cost over the scenarios, first steps shared
    CHANCE = "chance"  #: limits planned against the ``level`` quantile of the scenarios
    ROBUST = "robust"  #: limits planned against the error model's upper bound


#: Default quantile level of the ``chance`` mode [-].
CHANCE_LEVEL_DEFAULT = 0.9
#: Default steps shared by every scenario copy: one hour of 10-minute steps (the MPC's re-solve period).
SHARED_STEPS_DEFAULT = 6
#: What ``scenario`` mode decides per scenario (``Uncertainty.recourse``).
RECOURSES = ("shed", "full")
#: Largest number of scenarios accepted [-].
MAX_SCENARIOS = 50


@dataclass(frozen=True)
class Uncertainty:
    """The PV forecast's spread and how to plan with it (S PV groups, N steps, K scenarios).

    Attributes
    ----------
    mode : :class:`UncertaintyMode`.
    scenarios_kw : (K, S, N) available PV per scenario, group and step [kW]; needed by ``scenario`` and
        ``chance``.
    upper_kw : (S, N) upper bound of the available PV per group and step [kW]; needed by ``robust``.
    level : quantile level of ``chance`` [-], in [0.5, 1].
    shared_steps : steps whose decisions every scenario shares (``scenario`` with ``recourse="full"``)
        [-], >= 1.
    recourse : what ``scenario`` mode lets differ between scenarios: ``"shed"`` (default; one heater plan
        for the horizon, the PV shed per scenario) or ``"full"`` (heaters and shed per scenario after the
        first ``shared_steps`` steps, the stacked two-stage MILP).
    """

    mode: UncertaintyMode = UncertaintyMode.DETERMINISTIC
    scenarios_kw: np.ndarray | None = None
    upper_kw: np.ndarray | None = None
    level: float = CHANCE_LEVEL_DEFAULT
    shared_steps: int = SHARED_STEPS_DEFAULT
    recourse: str = "shed"

    @property
    def n_scenarios(self) -> int:
        return 0 if self.scenarios_kw is None else int(np.asarray(self.scenarios_kw).shape[0])

    def cut(self, k: int) -> Uncertainty:
        """The same from step ``k`` of its horizon on."""
        return dataclasses.replace(
            self,
            scenarios_kw=None if self.scenarios_kw is None else np.asarray(self.scenarios_kw)[:, :, k:],
            upper_kw=None if self.upper_kw is None else np.asarray(self.upper_kw)[:, k:],
        )


def validate_uncertainty(u: object, n_pv: int, n: int) -> list[ValidationIssue]:
    """Every issue of ``u`` for a problem with ``n_pv`` PV groups and ``n`` steps."""
    f = "uncertainty"
    if not isinstance(u, Uncertainty):
        return [ValidationIssue(f, f"must be an Uncertainty or None, got {type(u).__name__}")]
    issues: list[ValidationIssue] = []
    if not isinstance(u.mode, UncertaintyMode):
        issues.append(ValidationIssue(f"{f}.mode", f"must be one of {[m.value for m in UncertaintyMode]}"))
        return issues
    if not (isinstance(u.level, int | float) and math.isfinite(u.level) and 0.5 <= u.level <= 1.0):
        issues.append(ValidationIssue(f"{f}.level", f"must be in [0.5, 1], got {u.level!r}"))
    if isinstance(u.shared_steps, bool) or not isinstance(u.shared_steps, int) or u.shared_steps < 1:
        issues.append(
            ValidationIssue(f"{f}.shared_steps", f"must be an integer >= 1, got {u.shared_steps!r}")
        )
    if u.recourse not in RECOURSES:
        issues.append(
            ValidationIssue(f"{f}.recourse", f"must be one of {list(RECOURSES)}, got {u.recourse!r}")
        )
    if u.scenarios_kw is not None:
        a = np.asarray(u.scenarios_kw, dtype=float)
        if a.ndim != 3 or a.shape[1:] != (n_pv, n) or not 1 <= a.shape[0] <= MAX_SCENARIOS:
            issues.append(
                ValidationIssue(
                    f"{f}.scenarios_kw",
                    f"must have shape (K, {n_pv}, {n}) with 1 <= K <= {MAX_SCENARIOS}, got {a.shape}",
                )
            )
        elif not np.all(np.isfinite(a)) or (a < 0).any():
            issues.append(ValidationIssue(f"{f}.scenarios_kw", "must be finite and >= 0"))
    elif u.mode in (UncertaintyMode.SCENARIO, UncertaintyMode.CHANCE):
        issues.append(ValidationIssue(f"{f}.scenarios_kw", f"mode {u.mode.value} needs PV scenarios"))
    if u.upper_kw is not None:
        b = np.asarray(u.upper_kw, dtype=float)
        if b.shape != (n_pv, n):
            issues.append(ValidationIssue(f"{f}.upper_kw", f"must have shape ({n_pv}, {n}), got {b.shape}"))
        elif not np.all(np.isfinite(b)) or (b < 0).any():
            issues.append(ValidationIssue(f"{f}.upper_kw", "must be finite and >= 0"))
    elif u.mode == UncertaintyMode.ROBUST:
        issues.append(ValidationIssue(f"{f}.upper_kw", "mode robust needs the PV upper bound"))
    return issues


def planning_curve_kw(u: Uncertainty) -> np.ndarray:
    """(S, N) PV that the ``chance`` / ``robust`` modes plan the limits against [kW], before the
    point-forecast floor and the rating cap of :func:`with_planning_curve`."""
    if u.mode == UncertaintyMode.CHANCE:
        return np.quantile(np.asarray(u.scenarios_kw, dtype=float), float(u.level), axis=0)
    if u.mode == UncertaintyMode.ROBUST:
        return np.asarray(u.upper_kw, dtype=float)
    raise ValueError(f"mode {u.mode.value} has no planning curve")


__all__ = [
    "CHANCE_LEVEL_DEFAULT",
    "MAX_SCENARIOS",
    "SHARED_STEPS_DEFAULT",
    "Uncertainty",
    "UncertaintyMode",
    "planning_curve_kw",
    "validate_uncertainty",
]
