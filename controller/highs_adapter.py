"""The one door to HiGHS: every ``highspy`` call of the controller, and the highspy 1.16 rules they follow.

Routes hand in arrays and get typed values back:

* :class:`LinearProgram`: an LP or MILP as arrays (costs, bounds, a CSC matrix, integrality);
* :func:`new_solver`: a quiet HiGHS instance with its options set;
* :class:`Solver`: pass a model, add columns, set a MIP start, run, copy the model as a MIP;
* :class:`Outcome`: the typed answer of a run (status, wording, solution, duals, objective, gap, bound).

The rules of highspy 1.16 kept here (each has a test in ``tests/controller/test_highs_adapter.py``):

1. ``setOptionValue``, ``passModel``, ``addCols`` and ``setSolution`` report a rejected input by a
   ``kError`` status, not by an exception, and go on with the input ignored; the adapter raises
   ``ValueError`` instead.
2. A MIP start is complete: one finite value per column. HiGHS rejects a shorter start (``kError``) and
   accepts a NaN, after which it reports a feasible solution with a NaN objective.
3. A run stopped by a limit (time, iterations, solutions, interrupt) has a solution only when
   ``primal_solution_status`` says feasible: :attr:`SolveStatus.FEASIBLE` with it, ``NO_SOLUTION``
   without. "Infeasible" and "primal infeasible or unbounded" are both :attr:`SolveStatus.INFEASIBLE`.
4. ``mip_gap`` is infinite for an LP and ``mip_dual_bound`` reads 0; the bound is known only when
   ``mip_node_count >= 0``, else NaN.
5. The ``threads`` of a process's first run fix HiGHS's global scheduler; a later run with other
   ``threads`` fails (:attr:`SolveStatus.ERROR`, no solution).
6. A MIP over the columns of a solved LP is solved on a fresh instance (:meth:`Solver.as_mip`), never by
   re-running the LP's instance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import highspy
import numpy as np
import scipy.sparse as sp

from controller.result import SolveStatus

#: HiGHS's infinity, for free bounds of columns and rows.
INF: float = float(highspy.kHighsInf)

#: Model statuses of a run stopped by a limit: a solution may or may not exist.
_LIMITS = (
    highspy.HighsModelStatus.kTimeLimit,
    highspy.HighsModelStatus.kIterationLimit,
    highspy.HighsModelStatus.kSolutionLimit,
    highspy.HighsModelStatus.kInterrupt,
)
_INFEASIBLE = (highspy.HighsModelStatus.kInfeasible, highspy.HighsModelStatus.kUnboundedOrInfeasible)


@dataclass(frozen=True)
class LinearProgram:
    """A minimisation ``min cost x`` s.t. ``row_lower <= a x <= row_upper``, ``col_lower <= x <= col_upper``.

    Attributes
    ----------
    cost : (n_col,) objective coefficients [EUR per unit of the column].
    col_lower, col_upper : (n_col,) column bounds (``-INF`` / ``INF`` for none).
    a : (n_row, n_col) constraint matrix, CSC; its entries are handed to HiGHS in their stored order.
    row_lower, row_upper : (n_row,) row bounds (``-INF`` / ``INF`` for none).
    integer : (n_col,) bool, integer columns; ``None`` for an LP.
    """

    cost: np.ndarray
    col_lower: np.ndarray
    col_upper: np.ndarray
    a: sp.csc_matrix
    row_lower: np.ndarray
    row_upper: np.ndarray
    integer: np.ndarray | None = None

    @classmethod
    def of_rows(cls, row_lower: np.ndarray, row_upper: np.ndarray) -> LinearProgram:
        """Rows without columns, (n_row,) bounds each; the columns come by :meth:`Solver.add_cols`."""
        empty = np.zeros(0)
        return cls(empty, empty, empty, sp.csc_matrix((np.asarray(row_lower).size, 0)), row_lower, row_upper)

    @property
    def n_col(self) -> int:
        return int(self.a.shape[1])

    @property
    def n_row(self) -> int:
        return int(self.a.shape[0])


_KINDS = (highspy.HighsVarType.kContinuous, highspy.HighsVarType.kInteger)


def _var_types(integer: np.ndarray) -> list[highspy.HighsVarType]:
    """HiGHS's integrality list of a (n_col,) bool array (the two members looked up, not built per column)."""
    return [_KINDS[t] for t in np.asarray(integer, dtype=bool).tolist()]


def highs_lp(lp: LinearProgram) -> highspy.HighsLp:
    """The ``HighsLp`` of ``lp`` (column-wise matrix, 32-bit indices)."""
    out = highspy.HighsLp()
    out.num_col_ = lp.n_col
    out.num_row_ = lp.n_row
    out.col_cost_ = lp.cost
    out.col_lower_ = lp.col_lower
    out.col_upper_ = lp.col_upper
    out.row_lower_ = lp.row_lower
    out.row_upper_ = lp.row_upper
    out.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    out.a_matrix_.start_ = lp.a.indptr.astype(np.int32)
    out.a_matrix_.index_ = lp.a.indices.astype(np.int32)
    out.a_matrix_.value_ = lp.a.data
    if lp.integer is not None:
        out.integrality_ = _var_types(lp.integer)
    return out


def status_of(model_status: highspy.HighsModelStatus, has_solution: bool) -> SolveStatus:
    """The controller's status of a HiGHS model status (rule 3)."""
    if model_status == highspy.HighsModelStatus.kOptimal:
        return SolveStatus.OPTIMAL
    if model_status in _INFEASIBLE:
        return SolveStatus.INFEASIBLE
    if model_status in _LIMITS:
        return SolveStatus.FEASIBLE if has_solution else SolveStatus.NO_SOLUTION
    return SolveStatus.ERROR


@dataclass(frozen=True)
class Outcome:
    """The answer of one run.

    Attributes
    ----------
    status : the controller's status (rule 3).
    termination : HiGHS's wording of its model status, e.g. ``"Time limit reached"``.
    x : (n_col,) primal values, ``None`` without a feasible solution.
    row_dual : (n_row,) row duals [EUR per unit of the row] (meaningful for a solved LP).
    objective : HiGHS's objective value, in the unit of the costs ([EUR] in the controller; ``inf`` without
        a solution).
    mip_gap : proven relative gap [-]: HiGHS's for an optimal or feasible MIP, 0 for an optimum without
        one (an LP), ``inf`` otherwise (rule 4).
    bound : proven lower bound on the objective [EUR], NaN when no branch-and-bound ran (rule 4).
    """

    status: SolveStatus
    termination: str
    x: np.ndarray | None
    row_dual: np.ndarray
    objective: float
    mip_gap: float
    bound: float

    @property
    def has_solution(self) -> bool:
        return self.x is not None


def _check(status: highspy.HighsStatus, what: str) -> None:
    """Raise on a ``kError`` status (rule 1); ``kWarning`` passes."""
    if status == highspy.HighsStatus.kError:
        raise ValueError(f"HiGHS rejected {what}")


class Solver:
    """One HiGHS instance, quiet, with its options set (see :func:`new_solver`)."""

    def __init__(self, **options: float | int | bool | str) -> None:
        # highspy.Highs adds a Python callback layer that the controller does not use
        self._h = highspy._core._Highs()
        self.set_option("output_flag", False)
        for name, value in options.items():
            self.set_option(name, value)

    def set_option(self, name: str, value: float | int | bool | str) -> None:
        """Set one HiGHS option (e.g. ``time_limit`` [s], ``mip_rel_gap`` [-], ``threads``)."""
        _check(self._h.setOptionValue(name, value), f"option {name}={value!r}")

    @property
    def n_col(self) -> int:
        return int(self._h.getNumCol())

    def pass_model(self, lp: LinearProgram) -> None:
        """Replace the instance's model by ``lp``."""
        _check(self._h.passModel(highs_lp(lp)), "the model")

    def add_cols(
        self, cost: np.ndarray, col_lower: np.ndarray, col_upper: np.ndarray, a: sp.csc_matrix
    ) -> None:
        """Append columns: (k,) costs and bounds, ``a`` (n_row, k) CSC in its stored entry order."""
        k = int(a.shape[1])
        if k == 0:
            return
        _check(
            self._h.addCols(
                k, np.asarray(cost, dtype=float), np.asarray(col_lower, dtype=float),
                np.asarray(col_upper, dtype=float), int(a.nnz), a.indptr[:-1].astype(np.int32),
                a.indices.astype(np.int32), np.asarray(a.data, dtype=float),
            ),
            "the columns",
        )  # fmt: skip

    def set_start(self, x: np.ndarray) -> None:
        """Hand a MIP start to HiGHS: (n_col,) finite values, one per column (rule 2)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_col,) or not np.all(np.isfinite(x)):
            raise ValueError(f"a MIP start needs {self.n_col} finite values, got shape {x.shape}")
        sol = highspy.HighsSolution()
        sol.col_value = x
        sol.value_valid = True
        _check(self._h.setSolution(sol), "the MIP start")

    def run(self) -> Outcome:
        """Solve the instance's model and read the outcome (rules 3 and 4)."""
        h = self._h
        h.run()
        ms = h.getModelStatus()
        info = h.getInfo()
        has_sol = info.primal_solution_status == highspy.SolutionStatus.kSolutionStatusFeasible
        status = status_of(ms, has_sol)
        solved = status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE)
        gap = float(info.mip_gap) if solved and math.isfinite(info.mip_gap) else math.inf
        if status == SolveStatus.OPTIMAL and has_sol and math.isinf(gap):
            gap = 0.0
        sol = h.getSolution()
        return Outcome(
            status=status,
            termination=h.modelStatusToString(ms),
            x=np.asarray(sol.col_value) if has_sol else None,
            row_dual=np.asarray(sol.row_dual),
            objective=float(info.objective_function_value),
            mip_gap=gap,
            bound=float(info.mip_dual_bound) if info.mip_node_count >= 0 else math.nan,
        )

    def as_mip(self, integer_cols: np.ndarray, **options: float | int | bool | str) -> Solver:
        """A fresh instance holding this instance's model with ``integer_cols`` (column indices) integer
        (rule 6), with ``options`` set."""
        lp = self._h.getLp()
        kinds = np.zeros(self.n_col, dtype=bool)
        kinds[np.asarray(integer_cols, dtype=np.int64)] = True
        lp.integrality_ = _var_types(kinds)
        out = Solver(**options)
        _check(out._h.passModel(lp), "the model")
        return out


def new_solver(**options: float | int | bool | str) -> Solver:
    """A quiet HiGHS instance with ``options`` set in the order given (a rejected value raises)."""
    return Solver(**options)


__all__ = ["INF", "LinearProgram", "Outcome", "Solver", "highs_lp", "new_solver", "status_of"]
