"""The year record the simulator runs on (:class:`ReferenceYear`), and what its readers share.

:mod:`plant_sim.inputs.reference_data` builds it from the embedded data, :mod:`plant_sim.inputs.data_io`
from a user's files; both import this module, neither imports the other's internals.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import numpy as np

from plant_sim import DATA_DIR
from plant_sim.inputs.gaps import GapReport
from plant_sim.inputs.pv_minute import DEFAULT_PV_MINUTE_MODEL
from plant_sim.timebase import MINUTES_PER_DAY

#: Where the embedded data set lives, and its file (built by ``scripts/build_reference_data.py``).
REFERENCE_FILE = "reference_year_2015.npz"


@dataclass(frozen=True)
class ReferenceYear:
    """Minute data of one simulated year (days with unrecoverable gaps removed).

    Attributes
    ----------
    day_start : numpy.ndarray
        Local-standard-time midnight of each kept day, shape (D,) [datetime64[m]].
    utc_offset_min : int
        Offset of local standard time from UTC [min] (60: UTC+01:00).
    p_load_kw : numpy.ndarray
        Passive load per bus (sum of its households), shape (D*1440, n_bus) [kW].
    q_load_kvar : numpy.ndarray
        Reactive passive load per bus, load convention (positive = consumed, inductive),
        shape (D*1440, n_bus) [kvar].
    pv_p_kw_per_kwp : numpy.ndarray
        PV AC active power per kWp installed, mean over the load buses, shape (D*1440,) [kW/kWp].
    pv_q_kvar_per_kwp : numpy.ndarray
        PV reactive power per kWp, generator convention (positive = injected), mean over the load buses,
        shape (D*1440,) [kvar/kWp].
    price_eur_per_mwh : numpy.ndarray
        Hourly day-ahead price, shape (D*24,) [EUR/MWh].
    hot_water_profile : numpy.ndarray
        Fraction of the daily hot-water draw per minute of the day, shape (1440,), sums to 1 [-].
    hot_water_kwh_per_household_day : float
        Daily hot-water demand per household [kWh].
    households_per_bus : int
        Households per load bus [-].
    gap_report : GapReport
        What the missing-data rule interpolated and dropped.
    source : str
        Where the data came from (``"embedded"`` or the user's file names).
    params : dict
        Parameters used to build the year (seed, power factors, disaggregation parameters, ...).
    pv_bus_p_kw_per_kwp : numpy.ndarray
        PV AC active power per kWp at each load bus, shape (D*1440, n_bus) [kW/kWp]; default (``None``):
        ``pv_p_kw_per_kwp`` at every bus (a read-only broadcast view).
    pv_bus_q_kvar_per_kwp : numpy.ndarray
        PV reactive power per kWp at each load bus, generator convention, shape (D*1440, n_bus)
        [kvar/kWp]; default: ``pv_q_kvar_per_kwp`` at every bus.
    pv_minute_model : str
        How the PV minutes and buses were made (:data:`plant_sim.inputs.pv_minute.PV_MINUTE_MODELS`, or
        ``"measured"`` for a user's one-minute series used as is).
    bus_households : tuple of int, optional
        Households at each load bus when they differ between buses (a year mapped onto another feeder,
        :func:`plant_sim.inputs.reference_data.load_reference_year`); ``None``: ``households_per_bus``
        at every bus [-].
    """

    day_start: np.ndarray
    utc_offset_min: int
    p_load_kw: np.ndarray
    q_load_kvar: np.ndarray
    pv_p_kw_per_kwp: np.ndarray
    pv_q_kvar_per_kwp: np.ndarray
    price_eur_per_mwh: np.ndarray
    hot_water_profile: np.ndarray
    hot_water_kwh_per_household_day: float
    households_per_bus: int
    gap_report: GapReport
    source: str = "embedded"
    params: dict = field(default_factory=dict, compare=False)
    pv_bus_p_kw_per_kwp: np.ndarray | None = None
    pv_bus_q_kvar_per_kwp: np.ndarray | None = None
    pv_minute_model: str = DEFAULT_PV_MINUTE_MODEL
    bus_households: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        shape = self.p_load_kw.shape
        if self.bus_households is not None and len(self.bus_households) != shape[1]:
            raise ValueError(f"bus_households must have {shape[1]} entries, got {len(self.bus_households)}")
        for name, mean in (
            ("pv_bus_p_kw_per_kwp", self.pv_p_kw_per_kwp),
            ("pv_bus_q_kvar_per_kwp", self.pv_q_kvar_per_kwp),
        ):
            value = getattr(self, name)
            if value is None:
                object.__setattr__(self, name, np.broadcast_to(np.asarray(mean)[:, None], shape))
            elif value.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {value.shape}")

    @property
    def n_days(self) -> int:
        """Number of kept days D [-]."""
        return int(self.day_start.shape[0])

    @property
    def n_bus(self) -> int:
        """Number of load buses [-]."""
        return int(self.p_load_kw.shape[1])

    @property
    def n_minutes(self) -> int:
        """Number of minutes D*1440 [-]."""
        return int(self.p_load_kw.shape[0])

    @property
    def n_households(self) -> int:
        """Households in the feeder [-]."""
        if self.bus_households is not None:
            return int(sum(self.bus_households))
        return self.n_bus * self.households_per_bus

    @property
    def minute_times(self) -> np.ndarray:
        """Local-standard-time start of every minute, shape (D*1440,) [datetime64[m]]."""
        offs = np.arange(MINUTES_PER_DAY).astype("timedelta64[m]")
        return (self.day_start.astype("datetime64[m]")[:, None] + offs[None, :]).ravel()

    @property
    def hour_times(self) -> np.ndarray:
        """Local-standard-time start of every price hour, shape (D*24,) [datetime64[m]]."""
        offs = (np.arange(24) * 60).astype("timedelta64[m]")
        return (self.day_start.astype("datetime64[m]")[:, None] + offs[None, :]).ravel()

    @property
    def dates(self) -> np.ndarray:
        """Kept dates, shape (D,) [datetime64[D]]."""
        return self.day_start.astype("datetime64[D]")

    @property
    def p_load_total_kw(self) -> np.ndarray:
        """Passive load of the whole feeder, shape (D*1440,) [kW]."""
        return self.p_load_kw.sum(axis=1)

    @property
    def hot_water_kwh_per_bus_day(self) -> float:
        """Daily hot-water demand of one bus [kWh]."""
        return self.hot_water_kwh_per_household_day * self.households_per_bus

    @property
    def hot_water_draw_kwh_per_bus_minute(self) -> np.ndarray:
        """Hot-water energy drawn per minute of the day at one bus, shape (1440,) [kWh]."""
        return self.hot_water_profile * self.hot_water_kwh_per_bus_day

    @property
    def capacity_factor(self) -> float:
        """PV capacity factor over the kept days: mean of ``pv_p_kw_per_kwp`` [-]."""
        return float(self.pv_p_kw_per_kwp.mean())

    @property
    def passive_kwh_per_household_year(self) -> float:
        """Passive consumption per household, mean over the kept days scaled to 365 days [kWh]."""
        e_kwh_per_day = self.p_load_kw.sum() / 60.0 / self.n_days
        return float(e_kwh_per_day * 365.0 / self.n_households)

    @property
    def data_start_rfc3339(self) -> str:
        """First kept minute as an RFC 3339 timestamp with its offset, e.g. ``2015-01-01T00:00:00+01:00``."""
        h, m = divmod(abs(self.utc_offset_min), 60)
        sign = "+" if self.utc_offset_min >= 0 else "-"
        return f"{self.day_start[0].astype('datetime64[s]')}{sign}{h:02d}:{m:02d}"


def q_from_cos_phi(p: np.ndarray, cos_phi: float) -> np.ndarray:
    """Reactive power at a constant power factor: ``q = p * tan(arccos(cos_phi))`` (same sign as p).

    Parameters
    ----------
    p : numpy.ndarray
        Active power [kW].
    cos_phi : float
        Power factor, ``0 < cos_phi <= 1`` [-].

    Returns
    -------
    numpy.ndarray
        Reactive power, same shape [kvar].
    """
    if not 0.0 < cos_phi <= 1.0:
        raise ValueError(f"cos_phi must be in (0, 1], got {cos_phi}")
    return p * np.tan(np.arccos(cos_phi))


def embedded_hot_water_profile(data_dir: Path | None = None) -> np.ndarray:
    """The embedded daily hot-water draw shape, shape (1440,), sums to 1 [-]."""
    path = (Path(data_dir) if data_dir is not None else DATA_DIR) / REFERENCE_FILE
    with np.load(path, allow_pickle=False) as z:
        return z["hot_water_profile"].astype(np.float64)


def embedded_load_variability(data_dir: Path | None = None) -> tuple[float, int]:
    """Minute variability of one embedded household: log-normal spread [-] and correlation window [min].

    The values fitted to the embedded measurements (``docs/data.md``); :func:`plant_sim.inputs.data_io.
    load_minutes` uses them for user load files coarser than one minute.
    """
    path = (Path(data_dir) if data_dir is not None else DATA_DIR) / REFERENCE_FILE
    with np.load(path, allow_pickle=False) as z:
        par = json.loads(str(z["meta_json"]))["parameters"]
    return float(par["load_sigma_log"]), int(par["load_window_min"])


def embedded_prices(data_dir: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The embedded year's hourly day-ahead prices before the missing-data rule.

    Returns
    -------
    day_start : numpy.ndarray
        Local-standard-time midnight of each day, shape (D,) [datetime64[m]].
    price_eur_per_mwh : numpy.ndarray
        Shape (D * 24,), NaN where the source has no price [EUR/MWh].
    """
    path = (Path(data_dir) if data_dir is not None else DATA_DIR) / REFERENCE_FILE
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta_json"]))
        price = z["price_eur_per_mwh"].astype(np.float64)
    day0 = np.datetime64(meta["first_day"], "m")
    return day0 + np.arange(int(meta["n_days"])) * np.timedelta64(1, "D"), price


_B = TypeVar("_B")
_F = TypeVar("_F")


def side_by_side(background: Callable[[], _B], foreground: Callable[[], _F]) -> tuple[_B, _F]:
    """``background()`` in a worker thread while ``foreground()`` runs in this one; both results.

    The year builders make the load's and the PV's minutes this way: each has its own random stream, so
    the results are those of one after the other, and numpy releases the GIL in the large array operations
    that make up most of both. An exception of either is raised, the foreground's first.
    """
    with ThreadPoolExecutor(max_workers=1) as pool:
        future = pool.submit(background)
        fg = foreground()
        return future.result(), fg
