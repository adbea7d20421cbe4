"""Inputs of one controller solve: the shrinking-horizon problem of eq. (1)-(7).

All arrays are 1-D numpy float arrays over the horizon's steps ``k = 0 .. N-1`` (N = steps to midnight),
with units in the names. ``validate_problem`` returns every issue; ``assert_valid_problem`` raises once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from controller.errors import ProblemValidationError, ValidationIssue

#: Controller step [min]: the paper's 10 minutes, 144 steps a day.
DT_MIN_DEFAULT = 10.0
#: Minutes in a (standard-time) day.
MINUTES_PER_DAY = 1440


class PvControl(StrEnum):
    """How a PV group can be curtailed (paper III.B)."""

    RAMP = "ramp"  #: continuous 0 <= P_shed <= P_PV (individually controlled inverter)
    ON_OFF = "on_off"  #: the whole group is switched off (P_shed = P_PV) or left on (binary)


@dataclass(frozen=True)
class EwhGroup:
    """One controllable EWH group: one binary, the members' summed power and SoC (paper III.B).

    Attributes
    ----------
    p_rated_kw : summed rated electric power of the members [kW].
    soc_kwh : summed state of charge at the start of the first step [kWh].
    soc_max_kwh : summed storage capacity [kWh].
    draw_kwh : forecast hot-water draw energy per step, shape (N,) [kWh].
    soc_terminal_min_kwh : eq. (5): minimum SoC at the end of the horizon [kWh]
        (the draw of the first step of the next day).
    on_before : on/off state during the step before the first one (for eq. 7).
    members : indices of the member units (e.g. bus numbers), informative only.
    """

    p_rated_kw: float
    soc_kwh: float
    soc_max_kwh: float
    draw_kwh: np.ndarray
    soc_terminal_min_kwh: float = 0.0
    on_before: bool = False
    members: tuple[int, ...] = ()


@dataclass(frozen=True)
class PvGroup:
    """One PV group.

    Attributes
    ----------
    p_rated_kw : summed rated power of the members [kWp].
    p_forecast_kw : forecast available PV power per step, shape (N,) [kW].
    control : :class:`PvControl`; ``RAMP`` for individually controlled units, ``ON_OFF`` when grouped.
    members : indices of the member units, informative only.
    """

    p_rated_kw: float
    p_forecast_kw: np.ndarray
    control: PvControl = PvControl.RAMP
    members: tuple[int, ...] = ()


@dataclass(frozen=True)
class ControlProblem:
    """One solve: from step ``start_step`` of the day to midnight.

    Attributes
    ----------
    start_step : index of the first step within the day, 0 .. steps_per_day-1.
    price_eur_per_mwh : spot price per step, shape (N,) [EUR/MWh].
    p_load_kw : forecast passive load (all households, without EWHs) per step, shape (N,) [kW].
    ewh_groups, pv_groups : the controllable groups.
    p_min_kw, p_max_kw : transformer limits of eq. (1) [kW]; p_min_kw is negative (backflow limit).
    c_shed_eur_per_kwh : PV shedding penalty [EUR/kWh] (0.95 x 0.36 feed-in tariff).
    c_sw_eur : switching penalty per on or off action of one group [EUR].
    dt_min : step length [min].
    ignore_grid : ``no_dr`` baseline: transformer limits and PV ignored (no shedding variables).
    """

    start_step: int
    price_eur_per_mwh: np.ndarray
    p_load_kw: np.ndarray
    ewh_groups: tuple[EwhGroup, ...]
    pv_groups: tuple[PvGroup, ...]
    p_min_kw: float
    p_max_kw: float
    c_shed_eur_per_kwh: float = 0.342
    c_sw_eur: float = 0.0
    dt_min: float = DT_MIN_DEFAULT
    ignore_grid: bool = False

    @property
    def n_steps(self) -> int:
        """Horizon length N [steps]."""
        return int(np.asarray(self.price_eur_per_mwh).shape[0])

    @property
    def steps_per_day(self) -> int:
        return round(MINUTES_PER_DAY / self.dt_min)

    @property
    def dt_h(self) -> float:
        """Step length [h]."""
        return self.dt_min / 60.0


def _check_array(issues: list[ValidationIssue], name: str, a: object, n: int, nonneg: bool) -> None:
    arr = np.asarray(a, dtype=float) if a is not None else None
    if arr is None or arr.ndim != 1:
        issues.append(ValidationIssue(name, f"must be a 1-D array of length {n}"))
        return
    if arr.shape[0] != n:
        issues.append(ValidationIssue(name, f"length {arr.shape[0]} does not match the horizon ({n} steps)"))
    if not np.all(np.isfinite(arr)):
        issues.append(ValidationIssue(name, "contains NaN or infinite values"))
    elif nonneg and np.any(arr < 0):
        issues.append(ValidationIssue(name, f"must be >= 0, min is {float(arr.min()):g}"))


def _check_arrays(issues: list[ValidationIssue], fields: list[tuple[str, object, bool]], n: int) -> None:
    """:func:`_check_array` on every ``(name, array, nonneg)``; one stacked test when all are fine."""
    try:
        stack = np.asarray([a for _, a, _ in fields], dtype=float)
    except (TypeError, ValueError):  # ragged or not numeric: field by field below
        stack = None
    if stack is not None and stack.shape == (len(fields), n) and np.isfinite(stack).all():
        nonneg_rows = np.array([nn for _, _, nn in fields], dtype=bool)
        if not (stack[nonneg_rows] < 0).any():
            return
    for name, a, nonneg in fields:
        _check_array(issues, name, a, n, nonneg)


def _check_scalar(issues: list[ValidationIssue], name: str, x: float, nonneg: bool = True) -> None:
    if not isinstance(x, int | float | np.floating | np.integer) or not math.isfinite(float(x)):
        issues.append(ValidationIssue(name, f"must be a finite number, got {x!r}"))
    elif nonneg and x < 0:
        issues.append(ValidationIssue(name, f"must be >= 0, got {x:g}"))


def validate_problem(p: ControlProblem) -> list[ValidationIssue]:
    """Return every issue of ``p`` (empty list when valid)."""
    issues: list[ValidationIssue] = []
    _check_scalar(issues, "dt_min", p.dt_min)
    if not issues and (p.dt_min <= 0 or MINUTES_PER_DAY % p.dt_min):
        issues.append(ValidationIssue("dt_min", f"must divide {MINUTES_PER_DAY} min, got {p.dt_min:g}"))
    if issues:
        return issues
    spd = p.steps_per_day
    n = p.n_steps
    if not isinstance(p.start_step, int | np.integer) or not 0 <= p.start_step < spd:
        issues.append(
            ValidationIssue("start_step", f"must be an integer in [0, {spd - 1}], got {p.start_step!r}")
        )
    elif n != spd - p.start_step:
        issues.append(
            ValidationIssue(
                "price_eur_per_mwh",
                f"horizon must run to midnight: {spd - p.start_step} steps from step {p.start_step}, got {n}",
            )
        )
    if n < 1:
        issues.append(ValidationIssue("price_eur_per_mwh", "horizon is empty"))
        return issues
    arrays: list[tuple[str, object, bool]] = [
        ("price_eur_per_mwh", p.price_eur_per_mwh, False),
        ("p_load_kw", p.p_load_kw, True),
    ]
    _check_scalar(issues, "p_min_kw", p.p_min_kw, nonneg=False)
    _check_scalar(issues, "p_max_kw", p.p_max_kw, nonneg=False)
    if not issues and p.p_min_kw >= p.p_max_kw:
        issues.append(ValidationIssue("p_min_kw", f"must be < p_max_kw ({p.p_max_kw:g}), got {p.p_min_kw:g}"))
    _check_scalar(issues, "c_shed_eur_per_kwh", p.c_shed_eur_per_kwh)
    _check_scalar(issues, "c_sw_eur", p.c_sw_eur)
    if len(p.ewh_groups) == 0:
        issues.append(ValidationIssue("ewh_groups", "at least one EWH group is required"))
    for i, g in enumerate(p.ewh_groups):
        f = f"ewh_groups[{i}]"
        for name in ("p_rated_kw", "soc_kwh", "soc_max_kwh", "soc_terminal_min_kwh"):
            _check_scalar(issues, f"{f}.{name}", getattr(g, name))
        arrays.append((f"{f}.draw_kwh", g.draw_kwh, True))
        if (
            all(math.isfinite(float(x)) for x in (g.soc_kwh, g.soc_max_kwh))
            and g.soc_kwh > g.soc_max_kwh + 1e-9
        ):
            issues.append(
                ValidationIssue(f"{f}.soc_kwh", f"{g.soc_kwh:g} exceeds soc_max_kwh {g.soc_max_kwh:g}")
            )
    for s, pv in enumerate(p.pv_groups):
        f = f"pv_groups[{s}]"
        _check_scalar(issues, f"{f}.p_rated_kw", pv.p_rated_kw)
        arrays.append((f"{f}.p_forecast_kw", pv.p_forecast_kw, True))
        if not isinstance(pv.control, PvControl):
            issues.append(ValidationIssue(f"{f}.control", f"must be one of {[c.value for c in PvControl]}"))
    _check_arrays(issues, arrays, n)
    return issues


def assert_valid_problem(p: ControlProblem) -> None:
    """Raise :class:`ProblemValidationError` with every issue of ``p``."""
    issues = validate_problem(p)
    if issues:
        raise ProblemValidationError(issues)


@dataclass(frozen=True)
class SolverOptions:
    """How to solve.

    Attributes
    ----------
    route : ``"fast"`` (production: bulk matrices, tightened bounds, decomposition, DP where exact),
        ``"highs"`` (plain bulk matrices to HiGHS), ``"pyomo"`` (reference model, HiGHS through Pyomo).
    time_limit_s : wall-clock limit of the solver [s]; at the limit the best incumbent is returned.
    mip_max_nodes : work limit: branch-and-bound nodes of each HiGHS MIP run of the route [-]; at the
        limit the best incumbent is returned (status ``feasible``), as at the time limit, but the answer
        does not depend on the machine's speed or load. ``None``: no work limit, only the time limit.
    mip_rel_gap : relative MIP gap at which the solver stops [-].
    threads : solver threads.
    mip_start_ewh_on : optional (G, N) 0/1 array used as a MIP start (e.g. the previous plan, shifted).
    """

    route: str = "fast"
    time_limit_s: float = 10.0
    mip_max_nodes: int | None = None
    mip_rel_gap: float = 1e-4
    threads: int = 1
    mip_start_ewh_on: np.ndarray | None = field(default=None, repr=False)
