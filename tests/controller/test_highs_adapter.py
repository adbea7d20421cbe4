"""The HiGHS adapter: the only importer of highspy, and each highspy 1.16 rule it keeps (module docstring of
:mod:`controller.highs_adapter`), on a model solved by hand.

The model: ``min -x0 - x1`` s.t. ``2 x0 + 2 x1 <= 3``, ``x >= 0``. As an LP its optimum is -1.5 (any
``x0 + x1 = 1.5``) with row dual -0.5; with integer ``x`` it is -1 (``x0 + x1 = 1``).
"""

from __future__ import annotations

import math
import subprocess
import sys

import highspy
import numpy as np
import pytest
import scipy.sparse as sp

from controller.highs_adapter import INF, LinearProgram, Outcome, new_solver, status_of
from controller.result import SolveStatus
from tests.test_layers import ROOT, _imports


def _model(integer: bool = True, row_upper: float = 3.0, row_lower: float = -INF) -> LinearProgram:
    return LinearProgram(
        cost=np.array([-1.0, -1.0]),
        col_lower=np.zeros(2),
        col_upper=np.full(2, INF),
        a=sp.csc_matrix(np.array([[2.0, 2.0]])),
        row_lower=np.array([row_lower]),
        row_upper=np.array([row_upper]),
        integer=np.ones(2, dtype=bool) if integer else None,
    )


def _run(lp: LinearProgram, start: np.ndarray | None = None, **options: float | int | bool | str) -> Outcome:
    solver = new_solver(threads=1, **options)
    solver.pass_model(lp)
    if start is not None:
        solver.set_start(start)
    return solver.run()


def test_only_the_adapter_imports_highspy() -> None:
    users = {mod for mod, names in _imports("controller").items() if "highspy" in names}
    assert users == {"controller/highs_adapter.py"}


def test_infinity_is_highs_infinity_and_frees_a_bound() -> None:
    assert INF == math.inf
    out = _run(_model(), time_limit=10.0)  # x <= INF and -INF <= row: free
    assert out.status == SolveStatus.OPTIMAL and out.objective == pytest.approx(-1.0)


def test_the_solver_is_quiet(capfd: pytest.CaptureFixture[str]) -> None:
    _run(_model())
    assert capfd.readouterr() == ("", "")


@pytest.mark.parametrize(
    "options",
    [{"time_limit": -1.0}, {"threads": 1.5}, {"no_such_option": 1}],
    ids=["below-its-bound", "wrong-type", "unknown"],
)
def test_rule_1_a_rejected_option_raises(options: dict) -> None:
    with pytest.raises(ValueError, match="HiGHS rejected option"):
        new_solver(**options)


def test_rule_1_a_rejected_model_raises() -> None:
    bad = LinearProgram(np.array([-1.0]), np.zeros(2), np.full(2, INF), sp.csc_matrix(np.array([[2.0, 2.0]])),
                        np.array([-INF]), np.array([3.0]))  # fmt: skip
    with pytest.raises(ValueError, match="HiGHS rejected the model"):
        new_solver().pass_model(bad)


@pytest.mark.parametrize("start", [[1.0], [1.0, np.nan], [1.0, 0.0, 0.0]], ids=["short", "nan", "long"])
def test_rule_2_an_incomplete_mip_start_raises(start: list[float]) -> None:
    solver = new_solver()
    solver.pass_model(_model())
    with pytest.raises(ValueError, match="MIP start needs 2 finite values"):
        solver.set_start(np.array(start))


def test_rule_2_a_complete_start_is_the_incumbent_and_leaves_the_optimum() -> None:
    # no time to search: the start [0, 1] is the answer
    out = _run(_model(), start=np.array([0.0, 1.0]), time_limit=0.0)
    assert out.status == SolveStatus.FEASIBLE and out.x is not None
    assert out.x.tolist() == [0.0, 1.0] and out.objective == -1.0
    # time to search, presolve on: a worse start [0, 0] (objective 0) ends at the optimum -1
    out = _run(_model(), start=np.zeros(2), time_limit=10.0)
    assert out.status == SolveStatus.OPTIMAL and out.objective == pytest.approx(-1.0)
    assert out.mip_gap == 0.0


def test_rule_3_time_limit_without_incumbent_is_no_solution() -> None:
    out = _run(_model(), time_limit=0.0)
    assert out.status == SolveStatus.NO_SOLUTION and out.termination == "Time limit reached"
    assert out.x is None and not out.has_solution and math.isinf(out.mip_gap)


def test_rule_3_time_limit_with_incumbent_is_feasible() -> None:
    out = _run(_model(), start=np.array([1.0, 0.0]), time_limit=0.0)
    assert out.status == SolveStatus.FEASIBLE and out.termination == "Time limit reached"
    assert out.has_solution and math.isinf(out.mip_gap)


def test_rule_3_infeasible_and_infeasible_or_unbounded_are_infeasible() -> None:
    # 1 <= 2 x0 + 2 x1 <= 1.5 holds for no integer x (the LP relaxation is feasible)
    out = _run(_model(row_lower=1.0, row_upper=1.5))
    assert out.status == SolveStatus.INFEASIBLE and out.x is None
    # no row limit: the MIP is unbounded, which HiGHS reports as "primal infeasible or unbounded"
    out = _run(_model(row_upper=INF))
    assert out.status == SolveStatus.INFEASIBLE and out.termination == "Primal infeasible or unbounded"


@pytest.mark.parametrize(
    "model_status",
    [
        highspy.HighsModelStatus.kTimeLimit,
        highspy.HighsModelStatus.kIterationLimit,
        highspy.HighsModelStatus.kSolutionLimit,
        highspy.HighsModelStatus.kInterrupt,
    ],
)
def test_rule_3_every_limit_maps_on_whether_there_is_a_solution(model_status) -> None:
    assert status_of(model_status, True) == SolveStatus.FEASIBLE
    assert status_of(model_status, False) == SolveStatus.NO_SOLUTION


def test_rule_3_other_statuses() -> None:
    assert status_of(highspy.HighsModelStatus.kOptimal, True) == SolveStatus.OPTIMAL
    assert status_of(highspy.HighsModelStatus.kUnbounded, True) == SolveStatus.ERROR  # an LP's ray
    assert status_of(highspy.HighsModelStatus.kNotset, False) == SolveStatus.ERROR


def test_rule_4_an_lp_has_gap_zero_and_no_bound() -> None:
    out = _run(_model(integer=False))
    assert out.status == SolveStatus.OPTIMAL and out.objective == pytest.approx(-1.5)
    assert out.x is not None and out.x.sum() == pytest.approx(1.5)
    assert out.row_dual.tolist() == pytest.approx([-0.5])
    assert out.mip_gap == 0.0 and math.isnan(out.bound)  # HiGHS itself reads gap inf, bound 0


def test_rule_4_a_mip_has_its_proven_bound() -> None:
    out = _run(_model())
    assert out.status == SolveStatus.OPTIMAL and out.objective == pytest.approx(-1.0)
    assert out.bound == pytest.approx(-1.0) and out.mip_gap == 0.0


def test_rule_5_a_second_thread_count_in_one_process_is_an_error() -> None:
    # in a fresh process, whose first run fixes the scheduler at one thread
    code = (
        "from tests.controller.test_highs_adapter import _model, new_solver\n"
        "for threads in (1, 2):\n"
        "    s = new_solver(threads=threads)\n"
        "    s.pass_model(_model())\n"
        "    out = s.run()\n"
        "    print(out.status.value, out.has_solution)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert done.stdout.split("\n")[:2] == ["optimal True", "error False"]


def test_rule_6_a_mip_copy_of_a_solved_lp() -> None:
    lp_solver = new_solver()
    lp_solver.pass_model(_model(integer=False))
    assert lp_solver.run().objective == pytest.approx(-1.5)
    mip = lp_solver.as_mip(np.array([0, 1]), time_limit=10.0)
    out = mip.run()
    assert out.status == SolveStatus.OPTIMAL and out.objective == pytest.approx(-1.0)
    assert lp_solver.run().objective == pytest.approx(-1.5)  # the LP's own instance stays an LP


def test_columns_added_to_a_model_of_rows() -> None:
    # column generation's start: the rows alone, then the columns in CSC order
    solver = new_solver()
    solver.pass_model(LinearProgram.of_rows(np.array([-INF]), np.array([3.0])))
    solver.add_cols(-np.ones(2), np.zeros(2), np.full(2, INF), sp.csc_matrix(np.array([[2.0, 2.0]])))
    assert solver.n_col == 2
    out = solver.run()
    assert out.objective == pytest.approx(-1.5) and out.row_dual.tolist() == pytest.approx([-0.5])
