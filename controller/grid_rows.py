"""Grid limit rows as dense arrays, and their values for a plan (shared by every route and the fallbacks).

A :class:`~controller.problem.GridLimitRow` ``r`` at step ``k`` has the value::

    value[r, k] = constant[r, k] + sum_g coef_ewh[r, g] * P_ewh[g] * B[g, k]
                                 + sum_s coef_pv[r, s] * (P_pv[s, k] - P_shed[s, k])

in the row's own unit (kW for a feeder head, p.u. for a voltage rise), bounded by ``lower[r] .. upper[r]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.problem import GridLimitRow
from controller.result import LimitViolation

#: Tolerance below which a row's excess is not reported as a violation [row unit].
ROW_TOL = 1e-6


@dataclass(frozen=True)
class RowArrays:
    """R grid rows stacked (G EWH groups, S PV groups, N steps).

    Attributes
    ----------
    names : (R,) row names.
    constant : (R, N) constant part [row unit].
    coef_ewh_per_kw : (R, G) coefficient on each EWH group's electric power [row unit per kW].
    coef_pv_per_kw : (R, S) coefficient on each PV group's delivered power [row unit per kW].
    lower, upper : (R,) limits [row unit], ``-inf`` / ``inf`` where absent.
    soft : (R,) bool, violation allowed at ``penalty_eur_per_unit_h``.
    penalty_eur_per_unit_h : (R,) penalty of a soft row's violation [EUR per row unit and hour].
    """

    names: tuple[str, ...]
    constant: np.ndarray
    coef_ewh_per_kw: np.ndarray
    coef_pv_per_kw: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    soft: np.ndarray
    penalty_eur_per_unit_h: np.ndarray

    @property
    def n_rows(self) -> int:
        """Number of rows R."""
        return len(self.names)


def stack_rows(rows: tuple[GridLimitRow, ...], g: int, s: int, n: int) -> RowArrays:
    """Dense arrays of validated ``rows`` for ``g`` EWH groups, ``s`` PV groups and ``n`` steps."""
    r = len(rows)
    return RowArrays(
        names=tuple(row.name for row in rows),
        constant=np.array([np.asarray(row.constant, dtype=float) for row in rows]).reshape(r, n),
        coef_ewh_per_kw=np.array([np.asarray(row.coef_ewh_per_kw, dtype=float) for row in rows]).reshape(
            r, g
        ),
        coef_pv_per_kw=np.array([np.asarray(row.coef_pv_per_kw, dtype=float) for row in rows]).reshape(r, s),
        lower=np.array([float(row.lower) for row in rows], dtype=float).reshape(r),
        upper=np.array([float(row.upper) for row in rows], dtype=float).reshape(r),
        soft=np.array([bool(row.soft) for row in rows], dtype=bool).reshape(r),
        penalty_eur_per_unit_h=np.array([float(row.penalty_eur_per_unit_h) for row in rows]).reshape(r),
    )


def has_unequal_rows(rows: RowArrays) -> bool:
    """Whether some row weighs the EWH groups it covers unequally (a voltage-rise row; a feeder head gives
    every group of its feeder the coefficient 1)."""
    for a in rows.coef_ewh_per_kw:
        nz = a[a != 0.0]
        if nz.size > 1 and not np.all(nz == nz[0]):
            return True
    return False


def no_rows(g: int, s: int, n: int) -> RowArrays:
    """The empty stack (R = 0)."""
    return stack_rows((), g, s, n)


def row_values(
    rows: RowArrays, p_ewh_kw: np.ndarray, on: np.ndarray, pv_kw: np.ndarray, shed_kw: np.ndarray
) -> np.ndarray:
    """Values of every row at every step, (R, N) [row unit].

    Parameters
    ----------
    rows : the stacked rows.
    p_ewh_kw : (G,) rated power per EWH group [kW].
    on : (G, N) 0/1 plan.
    pv_kw : (S, N) PV forecast per group [kW].
    shed_kw : (S, N) shed PV power per group [kW].
    """
    p_on_kw = p_ewh_kw[:, None] * np.asarray(on, dtype=float)
    return rows.constant + rows.coef_ewh_per_kw @ p_on_kw + rows.coef_pv_per_kw @ (pv_kw - shed_kw)


def row_excess(rows: RowArrays, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Amounts above ``upper`` and below ``lower``, ((R, N), (R, N)) [row unit], 0 where within."""
    over = np.maximum(values - rows.upper[:, None], 0.0)
    under = np.maximum(rows.lower[:, None] - values, 0.0)
    return over, under


def row_violations(rows: RowArrays, values: np.ndarray, dt_h: float) -> tuple[LimitViolation, ...]:
    """One :class:`LimitViolation` per row and broken side of the (R, N) ``values`` [row unit].

    ``limit`` is ``"grid_row_upper"`` / ``"grid_row_lower"`` and ``row`` the row's index; ``max_violation``
    [row unit], ``total`` integrated over the steps of ``dt_h`` [h] [row unit x h]. Hard and soft rows alike.
    """
    over, under = row_excess(rows, values)
    out: list[LimitViolation] = []
    for r in range(rows.n_rows):
        for limit, amount in (("grid_row_upper", over[r]), ("grid_row_lower", under[r])):
            idx = np.flatnonzero(amount > ROW_TOL)
            if idx.size:
                out.append(
                    LimitViolation(
                        limit=limit,
                        group=None,
                        max_violation=float(amount.max()),
                        total=float(amount[idx].sum() * dt_h),
                        steps=tuple(int(i) for i in idx),
                        row=r,
                    )
                )
    return tuple(out)


__all__ = [
    "ROW_TOL",
    "RowArrays",
    "has_unequal_rows",
    "no_rows",
    "row_excess",
    "row_values",
    "row_violations",
    "stack_rows",
]
