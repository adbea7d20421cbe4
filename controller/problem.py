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
from controller.uncertainty import Uncertainty, validate_uncertainty

#: Controller step [min]: the paper's 10 minutes, 144 steps a day.
DT_MIN_DEFAULT = 10.0
#: Minutes in a (standard-time) day.
MINUTES_PER_DAY = 1440
#: Penalty on a transformer-limit violation [EUR/kWh] (about 300 x the shedding penalty); also the default
#: penalty of a soft :class:`GridLimitRow` [EUR per row unit and hour].
PENALTY_GRID_EUR_PER_KWH = 100.0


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
    p_forecast_kw : forecast available PV power per step (the step's mean), shape (N,) [kW].
    control : :class:`PvControl`; ``RAMP`` for individually controlled units, ``ON_OFF`` when grouped.
    members : indices of the member units, informative only.
    p_peak_kw : optional largest available PV power within each step (e.g. its largest minute), shape (N,)
        [kW], ``p_forecast_kw <= p_peak_kw <= max(p_rated_kw, p_forecast_kw)``. Eq. (1)'s backflow side and
        the grid rows are then planned against the peak, the energy terms keep the mean
        (:mod:`controller.pv_peak`). ``None``: the mean everywhere.
    """

    p_rated_kw: float
    p_forecast_kw: np.ndarray
    control: PvControl = PvControl.RAMP
    members: tuple[int, ...] = ()
    p_peak_kw: np.ndarray | None = None


@dataclass(frozen=True)
class GridLimitRow:
    """One linear grid limit per step, beside the transformer limits of eq. (1).

    At every step ``k`` the row's value is::

        value[k] = constant[k] + sum_g coef_ewh[g] * P_ewh[g] * B[g, k]
                               + sum_s coef_pv[s] * (P_pv[s, k] - P_shed[s, k])

    and ``lower <= value[k] <= upper`` is required. A feeder-head limit is a row in kW with the feeder's
    uncontrolled load as ``constant``, ``coef_ewh = 1`` / ``coef_pv = -1`` for the groups on that feeder and
    0 for the others; a voltage limit is a row in p.u. with linearised voltage sensitivities as coefficients.

    Attributes
    ----------
    name : label in results and violations, e.g. ``"feeder 1 head"`` or ``"bus 20 voltage"``.
    constant : part of the value that does not depend on the decisions, shape (N,) [row unit].
    coef_ewh_per_kw : coefficient on each EWH group's electric power ``P_ewh[g] * B[g, k]``, shape (G,)
        [row unit per kW].
    coef_pv_per_kw : coefficient on each PV group's delivered power ``P_pv[s, k] - P_shed[s, k]``, shape (S,)
        [row unit per kW].
    lower, upper : limits of the value [row unit]; either may be infinite (``-inf`` / ``inf``).
    soft : a violation is allowed at ``penalty_eur_per_unit_h`` per row unit and hour (like the transformer
        limits); a hard row (``soft=False``) makes the problem infeasible instead.
    penalty_eur_per_unit_h : penalty of a soft row's violation [EUR per row unit and hour].
    """

    name: str
    constant: np.ndarray
    coef_ewh_per_kw: np.ndarray
    coef_pv_per_kw: np.ndarray
    lower: float = -math.inf
    upper: float = math.inf
    soft: bool = True
    penalty_eur_per_unit_h: float = PENALTY_GRID_EUR_PER_KWH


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
    ignore_grid : ``no_dr`` baseline: transformer limits, grid rows and PV ignored (no shedding variables).
    grid_rows : further linear grid limits (feeder heads, node voltages), see :class:`GridLimitRow`;
        empty gives eq. (1)-(7) with the transformer limits only.
    uncertainty : the PV forecast's spread and how to plan with it (:mod:`controller.uncertainty`);
        ``None``: the point forecast alone (deterministic).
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
    grid_rows: tuple[GridLimitRow, ...] = ()
    uncertainty: Uncertainty | None = None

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
    for s, pv in enumerate(p.pv_groups):
        if pv.p_peak_kw is not None:
            _check_peak(issues, f"pv_groups[{s}]", pv, n)
    _check_grid_rows(issues, p, n)
    if p.uncertainty is not None:
        issues.extend(validate_uncertainty(p.uncertainty, len(p.pv_groups), n))
    return issues


#: Tolerance of the peak-versus-mean and peak-versus-rating checks [kW].
_PEAK_TOL_KW = 1e-9


def _check_peak(issues: list[ValidationIssue], f: str, pv: PvGroup, n: int) -> None:
    """``pv.p_peak_kw``: shape (N,), finite, >= the forecast mean, <= the rating (or the mean above it)."""
    name = f"{f}.p_peak_kw"
    try:
        peak = np.asarray(pv.p_peak_kw, dtype=float)
    except (TypeError, ValueError):
        issues.append(ValidationIssue(name, f"must be a numeric 1-D array of length {n}"))
        return
    if peak.ndim != 1 or peak.shape[0] != n:
        issues.append(ValidationIssue(name, f"must have shape ({n},) (the horizon), got {peak.shape}"))
        return
    if not np.all(np.isfinite(peak)):
        issues.append(ValidationIssue(name, "contains NaN or infinite values"))
        return
    try:
        mean = np.asarray(pv.p_forecast_kw, dtype=float).reshape(n)
        rated = float(pv.p_rated_kw)
    except (TypeError, ValueError):
        return  # reported on p_forecast_kw / p_rated_kw
    if not (np.all(np.isfinite(mean)) and math.isfinite(rated)):
        return
    below = np.flatnonzero(peak < mean - _PEAK_TOL_KW)
    if below.size:
        k = int(below[0])
        issues.append(
            ValidationIssue(
                name,
                f"must be >= p_forecast_kw (the step mean) at every step: {below.size} step(s) below, "
                f"first step {k}: {peak[k]:g} < {mean[k]:g}",
            )
        )
    above = np.flatnonzero(peak > np.maximum(mean, rated) + _PEAK_TOL_KW)
    if above.size:
        k = int(above[0])
        issues.append(
            ValidationIssue(
                name,
                f"must be <= p_rated_kw ({rated:g} kWp) where the mean is not above it: {above.size} step(s) "
                f"above, first step {k}: {peak[k]:g}",
            )
        )


def _check_coef(issues: list[ValidationIssue], name: str, a: object, m: int, what: str) -> None:
    """A finite 1-D coefficient array of length ``m`` (one per ``what``)."""
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        issues.append(ValidationIssue(name, f"must be a numeric 1-D array of length {m} (one per {what})"))
        return
    if arr.ndim != 1 or arr.shape[0] != m:
        issues.append(ValidationIssue(name, f"must have shape ({m},) (one per {what}), got {arr.shape}"))
    elif not np.all(np.isfinite(arr)):
        issues.append(ValidationIssue(name, "contains NaN or infinite values"))


def _check_grid_rows(issues: list[ValidationIssue], p: ControlProblem, n: int) -> None:
    """Every issue of ``p.grid_rows``: shapes, NaN, bounds, penalty."""
    if not isinstance(p.grid_rows, tuple):
        issues.append(ValidationIssue("grid_rows", "must be a tuple of GridLimitRow"))
        return
    g, s = len(p.ewh_groups), len(p.pv_groups)
    for r, row in enumerate(p.grid_rows):
        f = f"grid_rows[{r}]"
        if not isinstance(row, GridLimitRow):
            issues.append(ValidationIssue(f, f"must be a GridLimitRow, got {type(row).__name__}"))
            continue
        if not isinstance(row.name, str) or not row.name:
            issues.append(ValidationIssue(f"{f}.name", "must be a non-empty string"))
        try:
            const = np.asarray(row.constant, dtype=float)
        except (TypeError, ValueError):
            const = None
        if const is None or const.ndim != 1 or const.shape[0] != n:
            shape = None if const is None else const.shape
            issues.append(
                ValidationIssue(f"{f}.constant", f"must have shape ({n},) (the horizon), got {shape}")
            )
        elif not np.all(np.isfinite(const)):
            issues.append(ValidationIssue(f"{f}.constant", "contains NaN or infinite values"))
        _check_coef(issues, f"{f}.coef_ewh_per_kw", row.coef_ewh_per_kw, g, "EWH group")
        _check_coef(issues, f"{f}.coef_pv_per_kw", row.coef_pv_per_kw, s, "PV group")
        lo_ok = isinstance(row.lower, int | float | np.floating | np.integer) and not math.isnan(row.lower)
        hi_ok = isinstance(row.upper, int | float | np.floating | np.integer) and not math.isnan(row.upper)
        if not lo_ok:
            issues.append(ValidationIssue(f"{f}.lower", f"must be a number or -inf, got {row.lower!r}"))
        elif row.lower == math.inf:
            issues.append(ValidationIssue(f"{f}.lower", "must not be +inf"))
        if not hi_ok:
            issues.append(ValidationIssue(f"{f}.upper", f"must be a number or inf, got {row.upper!r}"))
        elif row.upper == -math.inf:
            issues.append(ValidationIssue(f"{f}.upper", "must not be -inf"))
        if lo_ok and hi_ok and row.lower > row.upper:
            issues.append(
                ValidationIssue(f"{f}.lower", f"must be <= upper ({row.upper:g}), got {row.lower:g}")
            )
        if not isinstance(row.soft, bool | np.bool_):
            issues.append(ValidationIssue(f"{f}.soft", f"must be a bool, got {row.soft!r}"))
        _check_scalar(issues, f"{f}.penalty_eur_per_unit_h", row.penalty_eur_per_unit_h)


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
