"""Entry point of the controller core: :func:`solve`.

Validates the problem (raising :class:`~controller.errors.ProblemValidationError` with every issue), then
solves it by the chosen route. Infeasible solves, and solves stopped by the time or the work limit, are
statuses of the returned :class:`~controller.result.SolveResult`, never exceptions.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controller.errors import ProblemValidationError, SolverError, ValidationIssue
from controller.formulation import prepare
from controller.problem import ControlProblem, SolverOptions, assert_valid_problem
from controller.quantile_plan import with_planning_curve
from controller.result import SolveResult
from controller.uncertainty import UncertaintyMode

#: Solver routes: ``fast`` (default, exact decomposition + tightened MILP), ``highs`` (plain bulk MILP),
#: ``pyomo`` (reference model, HiGHS through Pyomo's appsi interface).
ROUTES = ("fast", "highs", "pyomo")


def validate_options(options: SolverOptions, problem: ControlProblem) -> list[ValidationIssue]:
    """Return every issue of ``options`` for ``problem``."""
    issues: list[ValidationIssue] = []
    if options.route not in ROUTES:
        issues.append(
            ValidationIssue("options.route", f"must be one of {list(ROUTES)}, got {options.route!r}")
        )
    if not (isinstance(options.time_limit_s, int | float) and math.isfinite(options.time_limit_s)) or (
        options.time_limit_s <= 0
    ):
        issues.append(ValidationIssue("options.time_limit_s", f"must be > 0, got {options.time_limit_s!r}"))
    nodes = options.mip_max_nodes
    if nodes is not None and (isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 1):
        issues.append(
            ValidationIssue("options.mip_max_nodes", f"must be None or an integer >= 1, got {nodes!r}")
        )
    if not (isinstance(options.mip_rel_gap, int | float) and 0 <= options.mip_rel_gap < 1):
        issues.append(
            ValidationIssue("options.mip_rel_gap", f"must be in [0, 1), got {options.mip_rel_gap!r}")
        )
    if not isinstance(options.threads, int) or options.threads < 1:
        issues.append(ValidationIssue("options.threads", f"must be an integer >= 1, got {options.threads!r}"))
    if options.mip_start_ewh_on is not None:
        a = np.asarray(options.mip_start_ewh_on, dtype=float)
        want = (len(problem.ewh_groups), problem.n_steps)
        if a.shape != want:
            issues.append(
                ValidationIssue("options.mip_start_ewh_on", f"must have shape {want}, got {a.shape}")
            )
        elif not np.all(np.isfinite(a)):
            issues.append(ValidationIssue("options.mip_start_ewh_on", "contains NaN or infinite values"))
    return issues


def solve(problem: ControlProblem, options: SolverOptions | None = None) -> SolveResult:
    """Solve one shrinking-horizon problem of eq. (1)-(7).

    With ``problem.uncertainty`` (:mod:`controller.uncertainty`): ``chance`` and ``robust`` are solved as
    the deterministic problem of :func:`controller.quantile_plan.with_planning_curve` by the chosen route,
    ``scenario`` by :func:`controller.scenario_route.solve_scenarios` (its candidate plans by the chosen
    route; with ``recourse="full"`` the stacked two-stage MILP to HiGHS, whatever the route).

    Parameters
    ----------
    problem : the problem; validated first.
    options : route, time limit [s], work limit [nodes], relative MIP gap [-], threads, MIP start;
        defaults to ``SolverOptions()`` (fast route, 10 s, no work limit, gap 1e-4, one thread).

    Returns
    -------
    SolveResult
        Status, objective split [EUR], proven gap, schedule and the soft limits that had to be broken.

    Raises
    ------
    ProblemValidationError
        The problem or the options are invalid (every issue listed).
    SolverError
        The solver library itself failed.
    """
    options = SolverOptions() if options is None else options
    assert_valid_problem(problem)
    issues = validate_options(options, problem)
    if issues:
        raise ProblemValidationError(issues)
    u = problem.uncertainty
    if u is not None and (problem.ignore_grid or u.mode == UncertaintyMode.DETERMINISTIC):
        problem = dataclasses.replace(problem, uncertainty=None)  # nothing of PV to plan against
    elif u is not None and u.mode == UncertaintyMode.SCENARIO:
        from controller.scenario_route import solve_scenarios

        try:
            return solve_scenarios(problem, options, solve_deterministic)
        except (ValueError, RuntimeError, TypeError) as exc:
            raise SolverError(f"scenario route failed: {exc}") from exc
    elif u is not None:
        problem = with_planning_curve(problem)
    return solve_deterministic(problem, options)


def solve_deterministic(problem: ControlProblem, options: SolverOptions) -> SolveResult:
    """Solve a valid problem without uncertainty by ``options.route`` (what :func:`solve` does after its
    checks and the uncertainty modes' transformation)."""
    pp = prepare(problem)
    try:
        if options.route == "fast":
            from controller.fast_route import solve_fast

            return solve_fast(pp, options)
        if options.route == "highs":
            from controller.highs_route import solve_highs

            return solve_highs(
                pp,
                options.time_limit_s,
                options.mip_rel_gap,
                options.threads,
                options.mip_start_ewh_on,
                mip_max_nodes=options.mip_max_nodes,
            )
        from controller.pyomo_route import solve_pyomo

        return solve_pyomo(pp, options)
    except (ValueError, RuntimeError, TypeError) as exc:  # solver library failures, not model outcomes
        raise SolverError(f"{options.route} route failed: {exc}") from exc
