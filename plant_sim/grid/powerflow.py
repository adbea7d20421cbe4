"""Year-long balanced AC power flow of a radial feeder (quasi-static time series, QSTS).

The engine is power-grid-model's batch power flow: the feeder is built once as a PGM model (nodes, lines,
one source at the busbar, one constant-power ``sym_load`` per injection bus) and the time series is fed as
batch updates of the loads, chunk by chunk, with only the outputs that are needed (node voltages, source
power, optionally line loading). The busbar is an ideal voltage source: the PGM source gets a short-circuit
power of 1e15 VA, so its internal impedance (1.6e-10 ohm at 400 V) is negligible.

Sign convention (every array here)
    **load positive**: ``p_kw > 0`` is consumption at the bus, PV feed-in is negative load
    (``p_kw = p_load_kw - p_pv_kw``); ``q_kvar > 0`` is inductive (consumed) reactive power.
    ``p_slack_kw > 0`` is power drawn from the busbar (transformer) into the feeder; reverse flow is negative.
    ``p_slack_kw = sum(p_kw) + p_loss_kw`` holds exactly for every snapshot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant_sim.errors import PlantSimError
from plant_sim.grid.feeder import Feeder

DEFAULT_CHUNK_SIZE = 2**15
"""Snapshots per batch call (bounds memory: about 20 MB of PGM buffers per chunk for a 21-bus feeder)."""

SOURCE_SK_VA = 1e15
"""Short-circuit power of the busbar source [VA]: large enough to make the busbar an ideal slack."""

METHODS = ("iterative_current", "newton_raphson")


class PowerFlowError(PlantSimError, RuntimeError):
    """The power flow did not converge (or rejected its inputs) for at least one snapshot."""


@dataclass(frozen=True, eq=False)
class PowerFlowResult:
    """Results of a time-series power flow over T snapshots.

    Attributes
    ----------
    bus_ids : numpy.ndarray
        Injection bus ids, column order of ``v_pu``, shape (n_load_bus,).
    v_slack_pu : float
        Busbar voltage [p.u.] (fixed).
    v_pu : numpy.ndarray or None
        Voltage magnitude at every injection bus [p.u.], shape (T, n_load_bus); ``None`` when the run
        kept only the reductions (``keep_v=False``).
    v_max_pu, v_min_pu : numpy.ndarray
        Highest / lowest voltage over all buses, busbar included [p.u.], shape (T,).
    p_loss_kw : numpy.ndarray
        Active line losses of the feeder [kW], shape (T,).
    p_slack_kw : numpy.ndarray
        Active power drawn from the busbar (transformer) [kW], shape (T,); = sum of loads - PV + losses.
    q_slack_kvar : numpy.ndarray
        Reactive power drawn from the busbar [kvar], shape (T,).
    line_loading_max : numpy.ndarray or None
        Highest current of each line over the run relative to its rating [-], shape (n_line,);
        ``None`` unless requested (``line_loading=True``).
    """

    bus_ids: np.ndarray
    v_slack_pu: float
    v_pu: np.ndarray | None
    v_max_pu: np.ndarray
    v_min_pu: np.ndarray
    p_loss_kw: np.ndarray
    p_slack_kw: np.ndarray
    q_slack_kvar: np.ndarray
    line_loading_max: np.ndarray | None = None

    @property
    def n_snapshots(self) -> int:
        """Number of snapshots T."""
        return int(self.p_slack_kw.shape[0])

    @property
    def max_rise_pu(self) -> np.ndarray:
        """Largest voltage rise over the busbar, ``max(V_node) - V_busbar`` [p.u.], shape (T,)."""
        return self.v_max_pu - self.v_slack_pu


class PowerFlowEngine:
    """A feeder prepared for repeated batch power flows.

    Parameters
    ----------
    feeder : Feeder
        The radial feeder.
    method : {"iterative_current", "newton_raphson"}
        PGM calculation method. Iterative current is the faster one here (constant Y-bus factorisation,
        reused over the batch) and stays within about 1e-10 p.u. of Newton-Raphson at the default
        tolerance on the reference feeder.
    tolerance_pu : float
        Convergence tolerance on the voltage [p.u.].
    max_iterations : int
        Iteration limit per snapshot.
    """

    def __init__(
        self,
        feeder: Feeder,
        *,
        method: str = "iterative_current",
        tolerance_pu: float = 1e-8,
        max_iterations: int = 100,
    ):
        from power_grid_model import (
            CalculationMethod,
            ComponentType,
            DatasetType,
            PowerGridModel,
            initialize_array,
        )

        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        self.feeder = feeder
        self.method = method
        self.tolerance_pu = float(tolerance_pu)
        self.max_iterations = int(max_iterations)
        self._ct = ComponentType
        self._method = CalculationMethod[method]

        n_bus, n_line, n_load = feeder.n_bus, feeder.n_line, feeder.n_load_bus
        # PGM ids share one space: nodes 0..n_bus-1 (row positions), then lines, source, loads.
        node = initialize_array(DatasetType.input, ComponentType.node, n_bus)
        node["id"] = np.arange(n_bus)
        node["u_rated"] = feeder.bus["u_rated_v"]
        line = initialize_array(DatasetType.input, ComponentType.line, n_line)
        line["id"] = n_bus + np.arange(n_line)
        line["from_node"] = feeder.bus_index(feeder.line["from_bus"])
        line["to_node"] = feeder.bus_index(feeder.line["to_bus"])
        line["from_status"] = 1
        line["to_status"] = 1
        line["r1"] = feeder.line["r_ohm"]
        line["x1"] = feeder.line["x_ohm"]
        line["c1"] = feeder.line["c_nf"] * 1e-9
        line["tan1"] = 0.0
        line["i_n"] = feeder.line["i_max_a"]
        source = initialize_array(DatasetType.input, ComponentType.source, 1)
        source["id"] = n_bus + n_line
        source["node"] = feeder.bus_index([feeder.slack_bus])[0]
        source["status"] = 1
        source["u_ref"] = feeder.v_slack_pu
        source["sk"] = SOURCE_SK_VA
        load = initialize_array(DatasetType.input, ComponentType.sym_load, n_load)
        load["id"] = n_bus + n_line + 1 + np.arange(n_load)
        load["node"] = np.flatnonzero(feeder.load_mask)
        load["status"] = 1
        load["type"] = 0  # constant power
        load["p_specified"] = 0.0
        load["q_specified"] = 0.0
        self._model = PowerGridModel(
            {
                ComponentType.node: node,
                ComponentType.line: line,
                ComponentType.source: source,
                ComponentType.sym_load: load,
            },
            system_frequency=feeder.f_hz,
        )
        self._load_nodes = load["node"].copy()

    def run(
        self,
        p_kw: np.ndarray,
        q_kvar: np.ndarray | None = None,
        *,
        keep_v: bool = True,
        v_dtype: type = np.float32,
        line_loading: bool = False,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        threads: int = 1,
    ) -> PowerFlowResult:
        """Solve the power flow of every snapshot.

        Parameters
        ----------
        p_kw : numpy.ndarray
            Active power per injection bus, load positive (PV feed-in negative) [kW], shape (T, n_load_bus)
            or (n_load_bus,) for one snapshot (then T = 1); columns in the order of ``feeder.load_bus_ids``.
        q_kvar : numpy.ndarray, optional
            Reactive power per injection bus, inductive load positive [kvar], same shape. Default 0.
        keep_v : bool
            Keep the full voltage matrix (otherwise only the per-snapshot max/min).
        v_dtype : numpy dtype
            Storage type of ``v_pu`` (float32 keeps about 1e-7 p.u.; use float64 for comparisons).
        line_loading : bool
            Also compute each line's highest loading over the run (costs about 10 % time).
        chunk_size : int
            Snapshots per batch call (memory bound).
        threads : int
            Threads of the PGM batch calculation: 1 sequential, 0 all hardware threads, n > 1 that many.

        Returns
        -------
        PowerFlowResult

        Raises
        ------
        ValueError
            If the inputs have the wrong shape or are not finite.
        PowerFlowError
            If PGM fails (e.g. no convergence at an infeasible load).
        """
        from power_grid_model.errors import PowerGridError

        ct = self._ct
        n_load = self.feeder.n_load_bus
        p = np.atleast_2d(np.asarray(p_kw, dtype=np.float64))
        q = np.zeros_like(p) if q_kvar is None else np.atleast_2d(np.asarray(q_kvar, dtype=np.float64))
        if p.ndim != 2 or p.shape[1] != n_load or q.shape != p.shape:
            raise ValueError(f"p_kw and q_kvar must have shape (T, {n_load}), got {p.shape} and {q.shape}")
        if not (np.isfinite(p).all() and np.isfinite(q).all()):
            raise ValueError("p_kw and q_kvar must be finite")
        n_t = p.shape[0]
        v_slack = float(self.feeder.v_slack_pu)
        v_out: np.ndarray | None = np.empty((n_t, n_load), dtype=v_dtype) if keep_v else None
        v_max = np.empty(n_t)
        v_min = np.empty(n_t)
        p_slack = np.empty(n_t)
        q_slack = np.empty(n_t)
        loading = np.zeros(self.feeder.n_line) if line_loading else None
        outputs: dict = {ct.node: ["u_pu"], ct.source: ["p", "q"]}
        if line_loading:
            outputs[ct.line] = ["loading"]
        threading = -1 if threads == 1 else int(threads)
        for start in range(0, n_t, max(1, int(chunk_size))):
            stop = min(n_t, start + int(chunk_size))
            update = {
                ct.sym_load: {
                    "p_specified": np.ascontiguousarray(p[start:stop] * 1e3),
                    "q_specified": np.ascontiguousarray(q[start:stop] * 1e3),
                }
            }
            try:
                out = self._model.calculate_power_flow(
                    update_data=update,
                    calculation_method=self._method,
                    error_tolerance=self.tolerance_pu,
                    max_iterations=self.max_iterations,
                    threading=threading,
                    output_component_types=outputs,
                )
            except PowerGridError as exc:
                raise PowerFlowError(f"power flow failed in snapshots {start}..{stop - 1}: {exc}") from exc
            u = out[ct.node]["u_pu"]
            v_max[start:stop] = u.max(axis=1)
            v_min[start:stop] = u.min(axis=1)
            if v_out is not None:
                v_out[start:stop] = u[:, self._load_nodes]
            p_slack[start:stop] = out[ct.source]["p"][:, 0] * 1e-3
            q_slack[start:stop] = out[ct.source]["q"][:, 0] * 1e-3
            if loading is not None:
                np.maximum(loading, out[ct.line]["loading"].max(axis=0), out=loading)
        p_loss = p_slack - p.sum(axis=1)
        return PowerFlowResult(
            bus_ids=self.feeder.load_bus_ids.copy(),
            v_slack_pu=v_slack,
            v_pu=v_out,
            v_max_pu=v_max,
            v_min_pu=v_min,
            p_loss_kw=p_loss,
            p_slack_kw=p_slack,
            q_slack_kvar=q_slack,
            line_loading_max=loading,
        )


def run_power_flow(
    feeder: Feeder,
    p_kw: np.ndarray,
    q_kvar: np.ndarray | None = None,
    *,
    method: str = "iterative_current",
    tolerance_pu: float = 1e-8,
    keep_v: bool = True,
    v_dtype: type = np.float32,
    line_loading: bool = False,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    threads: int = 1,
) -> PowerFlowResult:
    """Year-long (or any length) power flow of ``feeder`` from the bus injections.

    Parameters
    ----------
    feeder : Feeder
        The radial feeder (busbar = slack at ``feeder.v_slack_pu``).
    p_kw : numpy.ndarray
        Active power per injection bus [kW], **load positive, PV feed-in negative**, shape (T, n_load_bus)
        (e.g. T = 525,600 minutes of a year), columns in the order of ``feeder.load_bus_ids``.
    q_kvar : numpy.ndarray, optional
        Reactive power per injection bus, inductive load positive [kvar], shape (T, n_load_bus). Default 0.
    method, tolerance_pu
        See :class:`PowerFlowEngine`.
    keep_v, v_dtype, line_loading, chunk_size, threads
        See :meth:`PowerFlowEngine.run`.

    Returns
    -------
    PowerFlowResult
        ``v_pu`` (T, n_load_bus) [p.u.], ``v_max_pu``/``v_min_pu`` (T,) [p.u.], ``p_loss_kw`` (T,) [kW],
        ``p_slack_kw`` (T,) [kW], ``q_slack_kvar`` (T,) [kvar].
    """
    engine = PowerFlowEngine(feeder, method=method, tolerance_pu=tolerance_pu)
    return engine.run(
        p_kw,
        q_kvar,
        keep_v=keep_v,
        v_dtype=v_dtype,
        line_loading=line_loading,
        chunk_size=chunk_size,
        threads=threads,
    )
