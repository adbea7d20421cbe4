"""Linearised voltage rise of a radial network (LinDistFlow): sensitivities and limit rows.

Model
    Balanced, positive sequence, lossless flows (LinDistFlow, Baran & Wu 1989). With the per-unit squared
    voltages ``w = v**2`` the branch equations of a radial network without losses are linear::

        w_i - w_0 = 2 * sum_j (R_ij * p_j + X_ij * q_j)

    where ``p_j``, ``q_j`` are the net injections at bus j (generator convention) and ``R_ij``, ``X_ij``
    the resistance and reactance of the path that the paths from the source to i and to j share (plus the
    transformer's impedance when the network has one). With ``w_i - w_0 ~ 2 * v_lin * (v_i - v_0)``::

        v_rise_pu[i] = v_i - v_0 ~ sum_j (R_ij * p_j + X_ij * q_j) / v_lin

    In physical units, for a three-phase system of line-to-line voltage ``v_nom_v`` and injections in kW
    and kvar, the coefficients are ``R_ij [ohm] * 1e3 / v_nom_v**2 / v_lin_pu`` [p.u./kW] (and X likewise
    [p.u./kvar]).

    ``v_0`` is the source voltage: the busbar (slack bus) when the network has no transformer impedance,
    else the voltage behind the transformer. ``v_lin_pu`` is the linearisation point.

Why the model is safe for a rise limit
    Dropping the losses only lowers the exact squared voltage: ``w_i <= w0 + 2 * D_i`` with ``D_i`` the
    lossless sum above (the line losses add to every upstream flow, and for a line the loss term
    ``-(r**2 + x**2) * l`` outweighs the ``+|z|**2 * l`` of DistFlow). Hence the exact rise
    ``r_i = (w_i - w0) / (v_i + v0) <= 2 * D_i / (2 * v0 + r_i)``. If the exact rise reaches a limit
    ``L > 0``, then ``r_i <= D_i / (v0 + L / 2)``: the model linearised at ``v_lin_pu <= v0 + L / 2``
    predicts at least ``L`` whenever the AC rise does, so a plan whose predicted rise stays below ``L``
    keeps the AC rise below ``L``. :func:`safe_linearisation_pu` gives that point (1.025 p.u. for a
    busbar at 1.01 p.u. and a 3 % limit); any lower ``v_lin_pu`` is safe too, only more conservative.
    The proof assumes non-negative line r and x and constant-power injections. The cables' shunt
    capacitance, which the model omits, raises the AC voltage slightly (4.6e-7 p.u. on the reference
    feeder at zero load).

Sign convention (every array here)
    **injection positive** (generator convention): ``p_inj_kw > 0`` is power fed into the network at the
    bus (PV minus load), ``q_inj_kvar > 0`` reactive power fed in (capacitive). A heater's power ``p_ewh_kw``
    enters as ``p_inj_kw = -p_ewh_kw``. A positive rise is a voltage above the source voltage.

Columns are the injection buses in :attr:`controller.network.RadialNetwork.injection_bus_ids` order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controller.errors import ProblemValidationError, ValidationIssue
from controller.network import RadialNetwork

V_RISE_MARGIN_PU = 1e-4
"""Planning margin on a linearised voltage-rise limit [p.u.]: :func:`voltage_rise_rows` limits the predicted
rise of every controlled node to ``limit - V_RISE_MARGIN_PU`` by default. Linearised at
:func:`safe_linearisation_pu` the model never understates a rise at the limit (module docstring; measured
over the reference year, docs/controller.md "Linearised voltage rise"), so the margin only covers what the
model omits, the capacitive rise (< 1e-6 p.u.), a hundred times over. It does not cover forecast errors or
the spread of the minutes within a step."""


def safe_linearisation_pu(v_source_pu: float, v_rise_limit_pu: float) -> float:
    """Highest linearisation voltage at which the model cannot understate a rise at the limit [p.u.].

    Parameters
    ----------
    v_source_pu : float
        Source (busbar) voltage [p.u.].
    v_rise_limit_pu : float
        Rise limit the model is used for [p.u.], > 0.

    Returns
    -------
    float
        ``v_source_pu + v_rise_limit_pu / 2`` [p.u.] (module docstring, "Why the model is safe").
    """
    return float(v_source_pu) + 0.5 * float(v_rise_limit_pu)


def common_path_impedance_ohm(network: RadialNetwork) -> tuple[np.ndarray, np.ndarray]:
    """Resistance and reactance that the source-to-bus paths of two injection buses share.

    Parameters
    ----------
    network : RadialNetwork

    Returns
    -------
    (r_ohm, x_ohm) : tuple of numpy.ndarray
        ``r_ohm[i, j]`` = sum of the line resistances on both the path to bus i and the path to bus j,
        plus ``network.transformer_r_ohm`` [ohm]; ``x_ohm`` likewise with reactances [ohm]. Shape
        (n_inj, n_inj), symmetric, rows and columns in ``injection_bus_ids`` order (n_inj = n_bus - 1).
    """
    a = network.path_incidence
    r_ohm = (a * network.line_r_ohm[None, :]) @ a.T + network.transformer_r_ohm
    x_ohm = (a * network.line_x_ohm[None, :]) @ a.T + network.transformer_x_ohm
    return r_ohm, x_ohm


@dataclass(frozen=True, eq=False)
class VoltageSensitivity:
    """Linear voltage-rise model of a set of nodes.

    Attributes
    ----------
    node_ids : numpy.ndarray
        Bus ids of the modelled nodes (rows), shape (n_nodes,).
    bus_ids : numpy.ndarray
        Injection bus ids (columns), shape (n_bus,), ``network.injection_bus_ids``.
    r_pu_per_kw : numpy.ndarray
        Rise at each node per kW injected at each bus [p.u./kW], shape (n_nodes, n_bus), >= 0.
    x_pu_per_kvar : numpy.ndarray
        Rise at each node per kvar injected at each bus [p.u./kvar], shape (n_nodes, n_bus), >= 0.
    v_lin_pu : float
        Voltage at which the model is linearised [p.u.].
    """

    node_ids: np.ndarray
    bus_ids: np.ndarray
    r_pu_per_kw: np.ndarray
    x_pu_per_kvar: np.ndarray
    v_lin_pu: float

    @property
    def n_nodes(self) -> int:
        """Number of modelled nodes [-]."""
        return int(self.node_ids.size)

    @property
    def n_bus(self) -> int:
        """Number of injection buses [-]."""
        return int(self.bus_ids.size)


def voltage_sensitivity(
    network: RadialNetwork,
    node_ids: Sequence[int] | np.ndarray | None = None,
    *,
    v_lin_pu: float,
) -> VoltageSensitivity:
    """LinDistFlow sensitivities of the voltage rise at ``node_ids`` to every bus injection.

    Parameters
    ----------
    network : RadialNetwork
    node_ids : array_like of int, optional
        Buses whose rise is modelled, shape (n_nodes,); the slack bus is allowed (its rise is the
        transformer's, zero without one). Default: every injection bus.
    v_lin_pu : float
        Linearisation voltage [p.u.]. For rise limits, :func:`safe_linearisation_pu` (e.g. 1.025 for a
        busbar at 1.01 p.u. and a 3 % limit) or lower; the source voltage gives the tangent model (an
        upper bound of the rise at every injection). No default: the safe value depends on the source
        voltage, which the network does not carry.

    Returns
    -------
    VoltageSensitivity
        ``r_pu_per_kw[n, j] = R_nj [ohm] * 1e3 / v_nom_v**2 / v_lin_pu`` [p.u./kW], ``x_pu_per_kvar``
        likewise, shape (n_nodes, n_bus).

    Raises
    ------
    ProblemValidationError
        If ``v_lin_pu`` is not positive (``v_lin_pu``) or a node is not a bus of the network
        (``node_ids[i]``).
    """
    issues: list[ValidationIssue] = []
    if not (np.isfinite(v_lin_pu) and v_lin_pu > 0):
        issues.append(ValidationIssue("v_lin_pu", f"must be > 0, got {v_lin_pu!r}"))
    inj = network.injection_bus_ids
    nodes = inj.copy() if node_ids is None else np.asarray(node_ids, dtype=np.int64).reshape(-1)
    col = {b: j for j, b in enumerate(inj.tolist())}
    for i, b in enumerate(nodes.tolist()):
        if b not in col and b != network.slack_bus:
            issues.append(ValidationIssue(f"node_ids[{i}]", f"{b} is not a bus of the network"))
    if issues:
        raise ProblemValidationError(issues)

    r_ohm, x_ohm = common_path_impedance_ohm(network)
    n_inj = inj.size
    # The slack bus shares only the transformer with every path.
    r_rows = np.vstack([r_ohm, np.full((1, n_inj), network.transformer_r_ohm)])
    x_rows = np.vstack([x_ohm, np.full((1, n_inj), network.transformer_x_ohm)])
    rows = np.array([col.get(b, n_inj) for b in nodes.tolist()], dtype=np.int64)
    scale = 1e3 / network.v_nom_v**2 / float(v_lin_pu)  # [ohm] -> [p.u./kW]
    r_pu = r_rows[rows] * scale
    x_pu = x_rows[rows] * scale
    for a in (nodes, r_pu, x_pu):
        a.setflags(write=False)
    return VoltageSensitivity(nodes, inj.copy(), r_pu, x_pu, float(v_lin_pu))


def _injections(sens: VoltageSensitivity, name: str, a: np.ndarray | None) -> np.ndarray | None:
    if a is None:
        return None
    arr = np.asarray(a, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != sens.n_bus:
        raise ProblemValidationError(
            [ValidationIssue(name, f"must have shape (T, {sens.n_bus}) or ({sens.n_bus},), got {arr.shape}")]
        )
    if not np.all(np.isfinite(arr)):
        raise ProblemValidationError([ValidationIssue(name, "contains NaN or infinite values")])
    return arr


def predict_rise_pu(
    sens: VoltageSensitivity, p_inj_kw: np.ndarray, q_inj_kvar: np.ndarray | None = None
) -> np.ndarray:
    """Linearised voltage rise at the model's nodes for given net injections.

    Parameters
    ----------
    sens : VoltageSensitivity
    p_inj_kw : numpy.ndarray
        Net active injection per bus, generator convention [kW], shape (T, n_bus) or (n_bus,).
    q_inj_kvar : numpy.ndarray, optional
        Net reactive injection per bus, generator convention [kvar], same shape. Default 0.

    Returns
    -------
    numpy.ndarray
        Rise over the source voltage [p.u.], shape (T, n_nodes) (or (n_nodes,) for 1-D input).
    """
    p = _injections(sens, "p_inj_kw", p_inj_kw)
    q = _injections(sens, "q_inj_kvar", q_inj_kvar)
    assert p is not None
    rise = p @ sens.r_pu_per_kw.T
    if q is not None:
        if q.shape != p.shape:
            raise ProblemValidationError(
                [ValidationIssue("q_inj_kvar", f"must have shape {p.shape}, got {q.shape}")]
            )
        rise = rise + q @ sens.x_pu_per_kvar.T
    return rise


@dataclass(frozen=True, eq=False)
class VoltageRiseRows:
    """Linear rows ``const_pu[t, n] + sum_c coef_pu_per_kw[n, c] * p_ctrl_inj_kw[t, c] <= limit_pu[n]``.

    Attributes
    ----------
    node_ids : numpy.ndarray
        Controlled nodes (rows), shape (n_nodes,).
    controlled_bus_ids : numpy.ndarray
        Bus of each controlled injection (columns), shape (n_ctrl,); a bus may appear more than once
        (e.g. two heaters at one bus).
    coef_pu_per_kw : numpy.ndarray
        Rise per kW of each controlled injection [p.u./kW], shape (n_nodes, n_ctrl), the same at every
        step. A heater's power enters with the minus sign (``p_ctrl_inj_kw = -p_ewh_kw``).
    const_pu : numpy.ndarray
        Rise of the forecast (uncontrolled) injections [p.u.], shape (T, n_nodes).
    limit_pu : numpy.ndarray
        Planned rise limit of each node, the allowed rise minus the margin [p.u.], shape (n_nodes,).
    """

    node_ids: np.ndarray
    controlled_bus_ids: np.ndarray
    coef_pu_per_kw: np.ndarray
    const_pu: np.ndarray
    limit_pu: np.ndarray


def voltage_rise_rows(
    network: RadialNetwork,
    sens: VoltageSensitivity,
    p_inj_forecast_kw: np.ndarray,
    controlled_bus_ids: Sequence[int] | np.ndarray,
    *,
    q_inj_forecast_kvar: np.ndarray | None = None,
    v_rise_limit_pu: float = 0.03,
    margin_pu: float = V_RISE_MARGIN_PU,
) -> VoltageRiseRows:
    """The linear voltage-rise limit rows of a plan, one per controlled node and step.

    Parameters
    ----------
    network : RadialNetwork
        The network ``sens`` was built from (maps the controlled buses to columns).
    sens : VoltageSensitivity
        Model of the controlled nodes (:func:`voltage_sensitivity`).
    p_inj_forecast_kw : numpy.ndarray
        Forecast net injection per bus without the controlled devices (PV minus passive load),
        generator convention [kW], shape (T, n_bus).
    controlled_bus_ids : array_like of int
        Bus of each controlled injection (heater, PV unit), shape (n_ctrl,).
    q_inj_forecast_kvar : numpy.ndarray, optional
        Forecast net reactive injection per bus [kvar], shape (T, n_bus). Default 0.
    v_rise_limit_pu : float
        Allowed rise over the source voltage [p.u.] (DACHCZ: 0.03).
    margin_pu : float
        Planning margin subtracted from the limit [p.u.] (default :data:`V_RISE_MARGIN_PU`).

    Returns
    -------
    VoltageRiseRows

    Raises
    ------
    ProblemValidationError
        For ill-shaped or non-finite forecasts, unknown controlled buses, a negative margin, a
        non-positive limit, or a model of another network.
    """
    issues: list[ValidationIssue] = []
    if not (np.isfinite(v_rise_limit_pu) and v_rise_limit_pu > 0):
        issues.append(ValidationIssue("v_rise_limit_pu", f"must be > 0, got {v_rise_limit_pu!r}"))
    if not (np.isfinite(margin_pu) and margin_pu >= 0):
        issues.append(ValidationIssue("margin_pu", f"must be >= 0, got {margin_pu!r}"))
    if not np.array_equal(sens.bus_ids, network.injection_bus_ids):
        issues.append(ValidationIssue("sens.bus_ids", "are not the network's injection buses"))
    if issues:
        raise ProblemValidationError(issues)
    p = np.atleast_2d(np.asarray(p_inj_forecast_kw, dtype=float))
    q = None if q_inj_forecast_kvar is None else np.atleast_2d(np.asarray(q_inj_forecast_kvar, dtype=float))
    const = np.atleast_2d(predict_rise_pu(sens, p, q))
    cols = network.injection_columns(controlled_bus_ids)
    coef = sens.r_pu_per_kw[:, cols]
    limit = np.full(sens.n_nodes, float(v_rise_limit_pu) - float(margin_pu))
    return VoltageRiseRows(sens.node_ids, network.injection_bus_ids[cols], coef, const, limit)
