"""The no-DR heater schedule: the controller's ``no_dr`` objective run in closed loop without PV.

Under no DR the controller heats at the cheapest spot prices and ignores PV and the transformer limits,
and without the guard the plant never touches PV, so the heaters' power does not depend on the PV
penetration: one closed loop at zero PV gives the schedule for every penetration. It is the heater
schedule of the load-correlation hosting capacity and of the backflow-limit derivation
(docs/decisions.md #5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from api.client import ControllerApi
from plant_sim.devices.ewh import EwhParams
from plant_sim.grid.feeder import Feeder
from plant_sim.inputs.reference_data import ReferenceYear
from plant_sim.loop.closed_loop import CHUNK_DAYS, ClosedLoop, Scenario
from plant_sim.loop.summary import switches_per_ewh_per_day
from plant_sim.timebase import MINUTES_PER_DAY


@dataclass(frozen=True, eq=False)
class NoDrSchedule:
    """Heater power under the no-DR schedule.

    Attributes
    ----------
    minute_index : rows of the year's minutes covered, shape (T,) [-].
    ewh_p_kw : heater power per bus, shape (T, n) [kW].
    switches_per_ewh_per_day : switching actions per heater and day [-].
    """

    minute_index: np.ndarray
    ewh_p_kw: np.ndarray
    switches_per_ewh_per_day: float


def no_dr_schedule(
    year: ReferenceYear,
    feeder: Feeder,
    client: ControllerApi,
    *,
    blocks: tuple[tuple[int, int], ...] | None = None,
    ewh: EwhParams | None = None,
    seed: int = 0,
    p_min_kw: float = -150.0,
    p_max_kw: float = 220.0,
    feeder_id: str = "no-dr-schedule",
) -> NoDrSchedule:
    """Run the no-DR closed loop at zero PV over ``blocks`` (default: the whole year).

    Parameters
    ----------
    year, feeder : the data and the feeder.
    client : the controller (any :class:`api.client.ControllerApi`).
    blocks : ``(start_day, n_days)`` runs of kept days; each starts from the seeded initial SoC.
    ewh : heater parameters (default: the reference heaters).
    seed : seed of the initial SoC [-].
    p_min_kw, p_max_kw : limits registered with the feeder (the no-DR objective ignores them) [kW].
    feeder_id : id under which the feeder is registered.
    """
    blocks = blocks or ((0, year.n_days),)
    rows, power, switches, days = [], [], 0.0, 0
    for start_day, n_days in blocks:
        sc = Scenario(
            mode="no_dr",
            penetration=0.0,
            guard=False,
            start_day=start_day,
            n_days=n_days,
            seed=seed,
            p_min_kw=p_min_kw,
            p_max_kw=p_max_kw,
            ewh=ewh or EwhParams(),
            feeder_id=feeder_id,
        )
        for res in ClosedLoop(year, feeder, sc, client).run_chunks(CHUNK_DAYS):
            chunk_days = res.ewh_cmd.shape[0] // MINUTES_PER_DAY
            power.append(res.plant.ewh_p_kw)
            switches += (
                switches_per_ewh_per_day(res.ewh_cmd, feeder.has_ewh, chunk_days, res.ewh_cmd_before)
                * chunk_days
            )
            del res  # not held while the next record is built
        rows.append(np.arange(start_day * MINUTES_PER_DAY, (start_day + n_days) * MINUTES_PER_DAY))
        days += n_days
    return NoDrSchedule(np.concatenate(rows), np.concatenate(power), switches / days)
