"""DACHCZ hosting capacity: the PV capacity at which zero load and all PV at rated power gives 3 % rise.

The DACHCZ rule (D-A-CH-CZ technical rules for the assessment of network disturbances) limits the voltage
rise caused by generation to 3 % at every node: ``V_node - V_busbar <= 0.03 p.u.``. Here the worst case of
the rule is evaluated with the AC power flow: no load, every PV unit at its rated power at cos phi = 1,
PV distributed over the buses by ``feeder.pv_share``. The capacity is found by root finding (Brent's
method, a bracketed bisection variant) on the installed kWp.

Penetration (docs/decisions.md #3 and #10) is energy based, so it needs the PV yield and the consumption:
``penetration = kWp per household * 8760 h * capacity factor / consumption per household [kWh]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from plant_sim.grid.feeder import Feeder
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.timebase import HOURS_PER_YEAR

DACHCZ_RISE_LIMIT_PU = 0.03
"""Voltage-rise limit of the DACHCZ rule [p.u.]."""


@dataclass(frozen=True)
class DachczResult:
    """DACHCZ hosting capacity of a feeder.

    Attributes
    ----------
    kwp_total : float
        Installed PV of the whole feeder at the limit [kWp].
    kwp_per_bus : numpy.ndarray
        PV per injection bus at the limit [kWp], shape (n_load_bus,) (0 where ``pv_share`` is 0).
    kwp_per_pv_bus : float
        Mean over the buses that carry PV [kWp] (the per-bus value when the PV is evenly distributed).
    kwp_per_household : float
        ``kwp_total`` over all households of the feeder [kWp].
    max_rise_pu : float
        Largest rise over the busbar reached at ``kwp_total`` [p.u.] (= the limit within the tolerance).
    rise_limit_pu : float
        The limit used [p.u.].
    """

    kwp_total: float
    kwp_per_bus: np.ndarray
    kwp_per_pv_bus: float
    kwp_per_household: float
    max_rise_pu: float
    rise_limit_pu: float

    def penetration(self, capacity_factor: float, consumption_kwh_per_household: float) -> float:
        """Energy penetration at the DACHCZ capacity [-]; see :func:`penetration`."""
        return penetration(self.kwp_per_household, capacity_factor, consumption_kwh_per_household)


def penetration(
    kwp_per_household: float, capacity_factor: float, consumption_kwh_per_household: float
) -> float:
    """PV penetration: yearly PV energy over yearly consumption [-].

    Parameters
    ----------
    kwp_per_household : float
        Installed PV per household [kWp].
    capacity_factor : float
        Yearly PV energy over (kWp * 8760 h) [-].
    consumption_kwh_per_household : float
        Yearly consumption of a household, passive load and water heating [kWh].

    Returns
    -------
    float
        ``kwp_per_household * 8760 * capacity_factor / consumption_kwh_per_household`` [-].
    """
    return kwp_per_household * HOURS_PER_YEAR * capacity_factor / consumption_kwh_per_household


def kwp_per_household_at_penetration(
    penetration_fraction: float, capacity_factor: float, consumption_kwh_per_household: float
) -> float:
    """Inverse of :func:`penetration`: installed PV per household [kWp] for a penetration [-]."""
    return penetration_fraction * consumption_kwh_per_household / (HOURS_PER_YEAR * capacity_factor)


def max_rise_at(
    feeder: Feeder, kwp_total: float | np.ndarray, *, engine: PowerFlowEngine | None = None
) -> np.ndarray:
    """Largest voltage rise over the busbar with zero load and all PV at rated power (cos phi = 1).

    Parameters
    ----------
    feeder : Feeder
    kwp_total : float or numpy.ndarray
        Installed PV of the feeder [kWp], scalar or shape (K,) for K cases in one batch.
    engine : PowerFlowEngine, optional
        A prepared engine of ``feeder`` (built if not given).

    Returns
    -------
    numpy.ndarray
        ``max(V_node) - V_busbar`` [p.u.], shape (K,).
    """
    engine = (
        engine if engine is not None else PowerFlowEngine(feeder, method="newton_raphson", tolerance_pu=1e-12)
    )
    kwp = np.atleast_1d(np.asarray(kwp_total, dtype=float))
    p_kw = -kwp[:, None] * feeder.pv_share[None, :]
    return engine.run(p_kw, keep_v=False).max_rise_pu


def dachcz_hosting_capacity(
    feeder: Feeder,
    *,
    rise_limit_pu: float = DACHCZ_RISE_LIMIT_PU,
    xtol_kwp: float = 1e-6,
    engine: PowerFlowEngine | None = None,
) -> DachczResult:
    """PV capacity at which the DACHCZ worst case (zero load, all PV at rated power) reaches the rise limit.

    Parameters
    ----------
    feeder : Feeder
        Feeder with PV shares (``feeder.pv_share`` must not be all zero).
    rise_limit_pu : float
        Voltage-rise limit [p.u.]; DACHCZ: 0.03.
    xtol_kwp : float
        Absolute tolerance of the root on the feeder's kWp [kWp].
    engine : PowerFlowEngine, optional
        A prepared engine of ``feeder``; default Newton-Raphson at 1e-12 p.u.

    Returns
    -------
    DachczResult
    """
    if not feeder.pv_share.sum() > 0:
        raise ValueError("feeder has no PV (all pv_share are 0)")
    engine = (
        engine if engine is not None else PowerFlowEngine(feeder, method="newton_raphson", tolerance_pu=1e-12)
    )

    def excess(kwp: float) -> float:
        return float(max_rise_at(feeder, kwp, engine=engine)[0]) - rise_limit_pu

    hi = 10.0 * feeder.n_load_bus
    while excess(hi) < 0:
        hi *= 2.0
        if hi > 1e7:
            raise ValueError("no voltage rise reaches the limit below 10 GWp")
    kwp_total = float(brentq(excess, 0.0, hi, xtol=xtol_kwp, rtol=1e-14, maxiter=200))
    kwp_per_bus = feeder.pv_kwp(kwp_total)
    households = int(feeder.households.sum())
    return DachczResult(
        kwp_total=kwp_total,
        kwp_per_bus=kwp_per_bus,
        kwp_per_pv_bus=float(kwp_per_bus[feeder.pv_share > 0].mean()),
        kwp_per_household=kwp_total / households if households else float("nan"),
        max_rise_pu=excess(kwp_total) + rise_limit_pu,
        rise_limit_pu=rise_limit_pu,
    )
