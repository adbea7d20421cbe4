"""The simulator's :class:`~plant_sim.grid.feeder.Feeder` as the controller's network description.

The controller's feeder-aware modes take a :class:`controller.network.RadialNetwork` (topology and series
impedances only). :func:`network_from_feeder` builds it from a feeder; the shunt capacitance, ratings,
lengths and bus attributes stay behind. The feeder's busbar is an ideal source (no transformer modelled),
so the network has no transformer impedance. Bus order is the feeder's, so the network's injection buses
are the feeder's load buses in the same column order.

The controller counts injections generator-positive and the power flow loads load-positive:
:func:`injection_kw` converts.
"""

from __future__ import annotations

import numpy as np

from controller.linear_voltage import voltage_sensitivity
from controller.network import RadialNetwork
from plant_sim.grid.feeder import Feeder


def network_from_feeder(feeder: Feeder) -> RadialNetwork:
    """The controller's description of ``feeder`` (buses, lines with r and x, slack bus, 400 V level).

    Parameters
    ----------
    feeder : Feeder

    Returns
    -------
    RadialNetwork
        ``bus_ids`` in ``feeder.bus`` order, lines in ``feeder.line`` order, ``v_nom_v`` the feeder's rated
        voltage [V], no transformer impedance.
    """
    return RadialNetwork(
        bus_ids=feeder.bus["id"],
        line_from=feeder.line["from_bus"],
        line_to=feeder.line["to_bus"],
        line_r_ohm=feeder.line["r_ohm"],
        line_x_ohm=feeder.line["x_ohm"],
        slack_bus=feeder.slack_bus,
        v_nom_v=feeder.u_rated_v,
    )


def injection_kw(p_load_kw: np.ndarray) -> np.ndarray:
    """Net injection, generator convention, from the power flow's net load (load positive).

    Parameters
    ----------
    p_load_kw : numpy.ndarray
        Net load per bus (consumption minus PV) [kW] or [kvar], any shape.

    Returns
    -------
    numpy.ndarray
        ``-p_load_kw`` [kW] or [kvar], same shape.
    """
    return -np.asarray(p_load_kw, dtype=float)


def bus_feeder(feeder: Feeder) -> np.ndarray:
    """Outgoing feeder of each load bus, numbered as the controller numbers the feeder heads
    (:attr:`controller.network.RadialNetwork.head_bus_ids` order), shape (n_load_bus,) int64."""
    network = network_from_feeder(feeder)
    row = {int(b): i for i, b in enumerate(network.bus_ids.tolist())}
    return np.array([network.feeder_of_bus[row[int(b)]] for b in feeder.load_bus_ids], dtype=np.int64)


def rise_sensitivity_pu_per_kw(feeder: Feeder, v_rise_limit_pu: float) -> np.ndarray:
    """LinDistFlow rise at each load bus per kW injected at each load bus, shape (n_load_bus, n_load_bus)
    [p.u./kW] (rows: the bus whose rise, columns: the injection; both in ``feeder.load_bus_ids`` order).

    Linearised at the voltage of a bus at the limit, ``v_slack_pu + v_rise_limit_pu``: the local slope
    ``dv/dp = R [ohm] * 1e3 / v_nom_v**2 / v`` where the real-time guard acts
    (:func:`controller.linear_voltage.voltage_sensitivity`).
    """
    network = network_from_feeder(feeder)
    sens = voltage_sensitivity(
        network, feeder.load_bus_ids, v_lin_pu=float(feeder.v_slack_pu) + float(v_rise_limit_pu)
    )
    cols = network.injection_columns(feeder.load_bus_ids)
    return np.asarray(sens.r_pu_per_kw[:, cols], dtype=float)
