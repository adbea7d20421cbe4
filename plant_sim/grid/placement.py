"""Where the heaters and the PV of a feeder sit, by a rule instead of the network file's own data.

Pure functions of a :class:`~plant_sim.grid.feeder.Feeder` that return a new feeder:

- :func:`with_heater_share`: heaters at a share of the households (one heater serves all households of its
  bus, so whole buses are chosen, in a seeded random order, until the share is reached);
- :func:`with_even_pv`: the PV spread over the households (each bus's share its households' share),
  whatever the network's generators say.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from plant_sim.grid.feeder import Feeder


def with_heater_share(feeder: Feeder, share: float, seed: int = 0) -> Feeder:
    """``feeder`` with heaters at about ``share`` of its households.

    The buses with households are taken in a random order (``seed``) and each gets a heater until the
    households served reach ``ceil(share * households)``; the other buses have none. ``share = 1`` puts a
    heater on every bus with households.

    Parameters
    ----------
    feeder : the feeder.
    share : share of the households served by a heater, ``0 < share <= 1`` [-].
    seed : seed of the order [-].

    Raises
    ------
    ValueError
        ``share`` outside (0, 1], naming it.
    """
    if not (isinstance(share, int | float) and math.isfinite(share) and 0.0 < share <= 1.0):
        raise ValueError(f"ewh_share must be in (0, 1], got {share!r}")
    bus = feeder.bus.copy()
    hh = bus["households"].astype(np.int64)
    candidates = np.flatnonzero((hh > 0) & (bus["id"] != feeder.slack_bus))
    order = np.random.default_rng(seed).permutation(candidates)
    target = math.ceil(share * int(hh[candidates].sum()) - 1e-9)
    served = np.cumsum(hh[order])
    chosen = order[: int(np.searchsorted(served, target)) + 1]
    bus["has_ewh"] = False
    bus["has_ewh"][chosen] = True
    return dataclasses.replace(feeder, bus=bus)


def with_even_pv(feeder: Feeder) -> Feeder:
    """``feeder`` with its PV spread over the households: each bus's ``pv_share`` its households' share."""
    bus = feeder.bus.copy()
    hh = bus["households"].astype(np.float64)
    hh[bus["id"] == feeder.slack_bus] = 0.0
    if hh.sum() <= 0:
        raise ValueError("pv_distribution even: the feeder has no households to spread the PV over")
    bus["pv_share"] = hh / hh.sum()
    return dataclasses.replace(feeder, bus=bus)
