"""The reference year: minute data for passive load, PV, prices and hot water, on one calendar.

Time base: local STANDARD time, a fixed UTC offset (``utc_offset_min = 60``, i.e. UTC+01:00, no
daylight-saving time), so every day has exactly 1440 minutes and 144 controller steps of 10 minutes.

The embedded year (``plant_sim/data/reference_year_2015.npz``, built by
``scripts/build_reference_data.py``, provenance and calibration in ``docs/data.md``) stores 15-minute
household profiles, 15-minute PV per kWp and hourly prices; :func:`load_reference_year` applies the
missing-data rule (:mod:`plant_sim.inputs.gaps`) and disaggregates to minutes
(:mod:`plant_sim.inputs.disaggregation`) at load time, seeded. :func:`load_user_year` reads bring-your-own
files (:mod:`plant_sim.inputs.data_io`). Both return a :class:`plant_sim.inputs.year.ReferenceYear`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import cast

import numpy as np

from plant_sim.inputs import pv_minute
from plant_sim.inputs.disaggregation import disaggregate_group_sums
from plant_sim.inputs.gaps import apply_gap_rule
from plant_sim.inputs.hot_water import HOT_WATER_KWH_PER_HOUSEHOLD_DAY
from plant_sim.inputs.pv_minute import DEFAULT_PV_MINUTE_MODEL
from plant_sim.inputs.year import DATA_DIR, REFERENCE_FILE, ReferenceYear, q_from_cos_phi, side_by_side
from plant_sim.timebase import MINUTES_PER_DAY

#: stored value of a missing load sample (profiles are stored as uint16 watts)
LOAD_MISSING = 65535


def _freeze(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


def household_day_index(n_days: int, shift_days: np.ndarray) -> np.ndarray:
    """Source day of every household-day after a whole-week shift (weekday alignment kept).

    Household ``h`` on day ``d`` replays day ``d + shift_days[h]`` of its source profile; where that
    falls outside the year it replays ``d - shift_days[h]`` instead (shifts are multiples of 7 days,
    so the weekday is always the same).

    Parameters
    ----------
    n_days : int
        Days in the year [-].
    shift_days : numpy.ndarray
        Shift per household, multiples of 7, shape (n_households,) [d].

    Returns
    -------
    numpy.ndarray
        Source day index, shape (n_households, n_days).
    """
    s = np.asarray(shift_days, dtype=np.int64)[:, None]
    d = np.arange(n_days)[None, :]
    fwd = d + s
    return np.where((fwd >= 0) & (fwd < n_days), fwd, d - s)


def households_15min_kw(
    profiles_w: np.ndarray,
    household_profile: np.ndarray,
    household_shift_days: np.ndarray,
    peak_exponent: float = 1.0,
) -> np.ndarray:
    """Build the households' 15-minute passive load from the source profiles (before calibration).

    Parameters
    ----------
    profiles_w : numpy.ndarray
        Source profiles on the simulation calendar, shape (n_days*96, n_profiles), NaN where missing [W].
    household_profile : numpy.ndarray
        Source profile of each household, shape (n_households,).
    household_shift_days : numpy.ndarray
        Whole-week shift of each household, shape (n_households,) [d].
    peak_exponent : float
        ``gamma`` of the optional peak sharpening ``p -> c_h * p**gamma`` (``c_h`` keeps each
        household's energy); 1 keeps the measured shapes [-].

    Returns
    -------
    numpy.ndarray
        Shape (n_days*96, n_households) [kW].
    """
    n = profiles_w.shape[0]
    n_days = n // 96
    prof3 = profiles_w.reshape(n_days, 96, -1)
    day_idx = household_day_index(n_days, household_shift_days)  # (H, D)
    hh = prof3[day_idx, :, np.asarray(household_profile)[:, None]]  # (H, D, 96)
    x = hh.reshape(hh.shape[0], n).T.astype(np.float64) / 1000.0
    if peak_exponent != 1.0:
        e_before = np.nansum(x, axis=0)
        x = x**peak_exponent
        x *= e_before / np.nansum(x, axis=0)
    return x


def households_on_buses(
    profile: np.ndarray, shift_days: np.ndarray, bus: np.ndarray, bus_households: Sequence[int] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The embedded households mapped onto a feeder with ``bus_households[b]`` households at bus ``b``.

    The embedded data holds ``R`` households (source profile, whole-week shift, bus of the reference
    feeder). ``None``, or counts equal to the reference's per bus, keep them as they are. Otherwise the
    feeder's ``H`` households take the embedded ones in turn (household ``j`` replays embedded household
    ``j mod R``), each repetition shifted by a further week (``7 * (j // R)`` days, weekday kept), and sit
    on the buses in column order, ``bus_households[0]`` on the first bus and so on.

    Parameters
    ----------
    profile, shift_days, bus : (R,) source profile, shift [d] and bus of each embedded household.
    bus_households : households per injection bus in column order, or ``None``.

    Returns
    -------
    (H,) source profile, shift [d] and bus (column index) of each household.
    """
    if bus_households is None:
        return profile, shift_days, bus
    counts = np.asarray(bus_households, dtype=np.int64)
    if np.any(counts < 0):
        raise ValueError("bus_households must be non-negative")
    reference = np.bincount(np.asarray(bus, dtype=np.int64))
    if counts.shape == reference.shape and np.array_equal(counts, reference):
        return profile, shift_days, bus
    n_ref = len(profile)
    j = np.arange(int(counts.sum()))
    src = j % n_ref
    shift = np.asarray(shift_days, dtype=np.int64)[src] + 7 * (j // n_ref)
    return (
        np.asarray(profile)[src],
        shift,
        np.repeat(np.arange(counts.size), counts),
    )


def _decode_load(stored: np.ndarray) -> np.ndarray:
    """uint16 watts with 65535 = missing, to float64 watts with NaN."""
    x = stored.astype(np.float64)
    x[stored == LOAD_MISSING] = np.nan
    return x


def _read_npz(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta_json")))
    return arrays, meta


@lru_cache(maxsize=4)  # one year is about 350 MB with per-bus PV; the reproduction uses 3 PV models
def _load_cached(
    seed: int,
    path: str,
    load_cos_phi: float | None,
    pv_cos_phi: float | None,
    peak_exponent: float | None,
    pv_minute_model: str,
    sites: tuple[tuple[tuple[float, float], ...], ...] | None,
    bus_households: tuple[int, ...] | None = None,
) -> ReferenceYear:
    arrays, meta = _read_npz(Path(path))
    household_profile, household_shift, household_bus = households_on_buses(
        arrays["household_profile"], arrays["household_shift_days"], arrays["household_bus"], bus_households
    )
    mapped = household_bus is not arrays["household_bus"]
    par = meta["parameters"]
    load_cos_phi = par["load_cos_phi"] if load_cos_phi is None else load_cos_phi
    pv_cos_phi = par["pv_cos_phi"] if pv_cos_phi is None else pv_cos_phi
    gamma = par["load_peak_exponent"] if peak_exponent is None else peak_exponent
    n_days = int(meta["n_days"])
    day0 = np.datetime64(meta["first_day"], "m")
    day_start = day0 + np.arange(n_days) * np.timedelta64(1, "D")

    hh_kw = households_15min_kw(
        _decode_load(arrays["load_profiles_w"]), household_profile, household_shift, gamma
    )
    pv15 = arrays["pv_p_kw_per_kwp_15min"].astype(np.float64)
    cs15 = arrays["pv_clear_sky_kw_per_kwp_15min"].astype(np.float64)
    price = arrays["price_eur_per_mwh"].astype(np.float64)
    filled, keep, report = apply_gap_rule(
        {"p_load_kw": (hh_kw, 15), "pv_p_kw_per_kwp": (pv15, 15), "price_eur_per_mwh": (price, 60)},
        day_start,
    )
    # Calibration to the paper's stated inputs (docs/calibration.md) over the KEPT days (the minute
    # disaggregation keeps the 15-minute means, so these hold exactly for the minute data too).
    n_kept = int(keep.sum())
    hh_kept = filled["p_load_kw"]
    hh_kept *= par["passive_kwh_per_household_year"] / (
        hh_kept.sum() * 0.25 / n_kept * 365.0 / hh_kept.shape[1]
    )
    pv_kept = filled["pv_p_kw_per_kwp"]
    pv_factor = par["pv_capacity_factor"] / pv_kept.mean()
    pv_kept *= pv_factor
    ss = np.random.SeedSequence([int(seed), 20150101])
    rng_load, rng_pv = (np.random.default_rng(s) for s in ss.spawn(2))
    n_bus = len(bus_households) if bus_households is not None else int(household_bus.max()) + 1
    p_load = np.zeros((hh_kept.shape[0] * 15, n_bus))

    def load_part() -> None:
        if hh_kept.shape[1]:
            with_hh = np.unique(household_bus)  # buses without households keep a zero column
            rank = np.searchsorted(with_hh, household_bus)
            p_load[:, with_hh] = disaggregate_group_sums(
                hh_kept, rank, par["load_sigma_log"], int(par["load_window_min"]), rng_load
            )

    cs_kept = cs15[np.repeat(keep, 96)] * pv_factor
    kept_days = day_start[keep]
    pv_params = pv_minute.PvMinuteParams.default()
    site_positions = (
        [np.asarray(b, dtype=np.float64) for b in sites] if sites is not None else _reference_sites()
    )
    # a mapped feeder's buses without households carry no PV: their columns repeat the mean series
    with_pv = np.unique(household_bus) if mapped else np.arange(n_bus)
    _, pv_some = side_by_side(
        load_part,
        lambda: pv_minute.pv_minutes(
            pv_minute_model,
            pv_kept,
            cs_kept,
            [site_positions[b] for b in with_pv],
            pv_minute.read_cloud_speed(kept_days),
            pv_params,
            rng_pv,
        ),
    )
    pv = pv_some.mean(axis=1)
    if with_pv.size == n_bus:
        pv_bus = pv_some
    else:
        pv_bus = np.repeat(pv[:, None], n_bus, axis=1)
        pv_bus[:, with_pv] = pv_some
    del pv_some
    q_load = q_from_cos_phi(p_load, load_cos_phi)
    # generator convention; an under-excited PV (absorbing, the usual voltage-support mode) would be
    # negative: the default cos phi = 1 gives zero.
    pv_q = -q_from_cos_phi(pv, pv_cos_phi)
    pv_bus_q = -q_from_cos_phi(pv_bus, pv_cos_phi) if pv_cos_phi < 1.0 else None
    hw = arrays["hot_water_profile"].astype(np.float64)
    _freeze(kept_days, p_load, q_load, pv, pv_q, pv_bus, filled["price_eur_per_mwh"], hw)
    if pv_bus_q is not None:
        _freeze(pv_bus_q)
    params = {
        "seed": int(seed),
        "load_cos_phi": load_cos_phi,
        "pv_cos_phi": pv_cos_phi,
        "load_peak_exponent": gamma,
        "pv_minute_model": pv_minute_model,
        "pv_minute_params": pv_params.source,
        **{
            k: v
            for k, v in par.items()
            if k not in ("load_cos_phi", "pv_cos_phi", "load_peak_exponent", "pv_sigma_max", "pv_window_min")
        },
    }
    return ReferenceYear(
        day_start=kept_days,
        utc_offset_min=int(meta["utc_offset_min"]),
        p_load_kw=p_load,
        q_load_kvar=q_load,
        pv_p_kw_per_kwp=pv,
        pv_q_kvar_per_kwp=pv_q,
        price_eur_per_mwh=filled["price_eur_per_mwh"],
        hot_water_profile=hw,
        hot_water_kwh_per_household_day=float(par.get("hot_water_kwh_per_household_day", 1.03)),
        households_per_bus=(
            int(meta["households_per_bus"])
            if not mapped
            else round(float(np.mean([h for h in cast(tuple, bus_households) if h > 0] or [0])))
        ),
        gap_report=report,
        source="embedded, mapped onto the feeder's households" if mapped else "embedded",
        params=params,
        pv_bus_p_kw_per_kwp=pv_bus,
        pv_bus_q_kvar_per_kwp=pv_bus_q,
        pv_minute_model=pv_minute_model,
        bus_households=tuple(int(h) for h in np.bincount(household_bus, minlength=n_bus)) if mapped else None,
    )


def _reference_sites() -> list[np.ndarray]:
    """Rooftop positions of the reference feeder's households, one (n_sites, 2) array per bus [m]."""
    from plant_sim.grid.feeder_geometry import rooftop_positions_m
    from plant_sim.grid.feeder_io import load_reference_feeder

    return rooftop_positions_m(load_reference_feeder())


def site_key(site_positions_m: Sequence[np.ndarray]) -> tuple[tuple[tuple[float, float], ...], ...]:
    """A hashable copy of per-bus rooftop positions (the cache key of :func:`load_reference_year`)."""
    return tuple(tuple((float(x), float(y)) for x, y in np.asarray(b, dtype=float)) for b in site_positions_m)


def load_reference_year(
    seed: int = 0,
    data_dir: Path | None = None,
    *,
    pv_minute_model: str = DEFAULT_PV_MINUTE_MODEL,
    site_positions_m: Sequence[np.ndarray] | None = None,
    load_cos_phi: float | None = None,
    pv_cos_phi: float | None = None,
    load_peak_exponent: float | None = None,
    households_per_bus: Sequence[int] | np.ndarray | None = None,
) -> ReferenceYear:
    """Load the embedded reference year (2015 calendar, 20 buses x 10 households), cached per arguments.

    With ``households_per_bus`` the same year is mapped onto another feeder: one load column per injection
    bus, its households replaying the embedded ones (:func:`households_on_buses`), every household
    calibrated to the same annual consumption, the PV at each bus from its rooftops (``site_positions_m``).

    Parameters
    ----------
    seed : int
        Seed of the minute disaggregation (load and PV) [-].
    data_dir : pathlib.Path, optional
        Directory holding ``reference_year_2015.npz``; default the package's ``plant_sim/data``.
    pv_minute_model : str
        How the 15-minute PV becomes one-minute PV at every bus
        (:data:`plant_sim.inputs.pv_minute.PV_MINUTE_MODELS`, ``docs/data.md``): ``"wvm"`` (default: each
        bus its own series, geographically smoothed), ``"point_sensor"`` (one noisy series at every bus) or
        ``"interpolated"``.
    site_positions_m : sequence of numpy.ndarray, optional
        Rooftop positions of each bus's households, one (n_sites, 2) array per bus [m]
        (:func:`plant_sim.grid.feeder_geometry.rooftop_positions_m`); default the reference feeder's.
    load_cos_phi : float, optional
        Power factor of the passive load (inductive); default from the data file (0.97) [-].
    pv_cos_phi : float, optional
        Power factor of the PV (under-excited when < 1); default from the data file (1.0) [-].
    load_peak_exponent : float, optional
        Opt-in peak sharpening exponent of the household profiles (see ``docs/data.md``); default
        from the data file (1.0: the measured shapes). The build report gives the value that would
        lift the yearly peak to the paper's 220 kW, at the price of unphysical bus peaks [-].
    households_per_bus : sequence of int, optional
        Households at each injection bus of the feeder simulated, in column order
        (``Feeder.households``); default the reference feeder's 20 x 10 [-].

    Returns
    -------
    ReferenceYear
        Arrays are read-only (the object is shared by the cache).
    """
    if pv_minute_model not in pv_minute.PV_MINUTE_MODELS:
        raise ValueError(
            f"pv_minute_model must be one of {list(pv_minute.PV_MINUTE_MODELS)}, got {pv_minute_model!r}"
        )
    path = (Path(data_dir) if data_dir is not None else DATA_DIR) / REFERENCE_FILE
    sites = None if site_positions_m is None else site_key(site_positions_m)
    hh = None if households_per_bus is None else tuple(int(h) for h in households_per_bus)
    return _load_cached(
        int(seed),
        str(path.resolve()),
        load_cos_phi,
        pv_cos_phi,
        load_peak_exponent,
        pv_minute_model,
        sites,
        hh,
    )


def load_user_year(
    load_path: str | Path,
    pv_path: str | Path,
    price_path: str | Path,
    hot_water_path: str | Path | None = None,
    *,
    utc_offset_min: int = 60,
    households_per_bus: int | Sequence[int] = 10,
    hot_water_kwh_per_household_day: float = HOT_WATER_KWH_PER_HOUSEHOLD_DAY,
    load_cos_phi: float = 0.97,
    pv_cos_phi: float = 1.0,
    pv_minute_model: str = DEFAULT_PV_MINUTE_MODEL,
    site_positions_m: Sequence[np.ndarray] | None = None,
    cloud_speed_m_per_s: float | None = None,
    seed: int = 0,
    min_days: int = 1,
) -> ReferenceYear:
    """Load a bring-your-own year (format in ``docs/data.md`` and :mod:`plant_sim.inputs.data_io`).

    Parameters
    ----------
    load_path, pv_path, price_path : str or pathlib.Path
        CSV or Parquet files with load per bus and PV per kWp (1, 5, 15, 30 or 60 minutes, coarser ones
        disaggregated to minutes keeping every interval's mean) and hourly prices.
    hot_water_path : str or pathlib.Path, optional
        Daily draw shape (24, 96 or 1440 values); default the embedded profile.
    utc_offset_min : int
        Local standard time of the simulation, minutes east of UTC [min].
    households_per_bus : int or sequence of int
        Households behind each bus, one number for all or one per bus column (``Feeder.households``) [-].
    hot_water_kwh_per_household_day : float
        Daily hot-water demand per household [kWh].
    load_cos_phi, pv_cos_phi : float
        Power factors used where the files have no reactive-power columns [-].
    pv_minute_model : str
        How the measured PV series becomes each bus's series
        (:func:`plant_sim.inputs.pv_minute.pv_minutes_from_measured`): ``"wvm"`` (default), ``"point_sensor"``
        (the measured minutes at every bus) or ``"interpolated"``.
    site_positions_m : sequence of numpy.ndarray, optional
        Rooftop positions per bus [m] (:func:`plant_sim.grid.feeder_geometry.rooftop_positions_m` of the
        feeder); default the reference feeder's (only for 20 buses).
    cloud_speed_m_per_s : float, optional
        Cloud speed of the WVM [m/s]; default ``plant_sim.inputs.pv_minute.USER_CLOUD_SPEED_M_PER_S``.
    seed : int
        Seed of the WVM's noise realisations and of the load disaggregation [-].
    min_days : int
        Days each file must span, first to last interval (365 for a hosting-capacity study) [-].

    Returns
    -------
    ReferenceYear

    Raises
    ------
    plant_sim.errors.DataValidationError
        Once, with every problem found in the files.
    """
    from plant_sim.inputs import data_io  # imports pandas: only for user files

    return data_io.read_user_year(
        load_path,
        pv_path,
        price_path,
        hot_water_path,
        utc_offset_min=utc_offset_min,
        households_per_bus=households_per_bus,
        hot_water_kwh_per_household_day=hot_water_kwh_per_household_day,
        load_cos_phi=load_cos_phi,
        pv_cos_phi=pv_cos_phi,
        pv_minute_model=pv_minute_model,
        site_positions_m=site_positions_m,
        cloud_speed_m_per_s=cloud_speed_m_per_s,
        seed=seed,
        min_days=min_days,
    )


def select_days(year: ReferenceYear, start_day: int, n_days: int) -> ReferenceYear:
    """A contiguous run of kept days of ``year`` (for short studies and tests).

    Parameters
    ----------
    year : the full year.
    start_day : index of the first kept day [-].
    n_days : number of days [-].

    Returns
    -------
    ReferenceYear
        Views of the same arrays (read-only); the gap report is the full year's.
    """
    if not (0 <= start_day and n_days >= 1 and start_day + n_days <= year.n_days):
        raise ValueError(
            f"days {start_day}..{start_day + n_days - 1} are outside the {year.n_days} kept days"
        )
    m = slice(start_day * MINUTES_PER_DAY, (start_day + n_days) * MINUTES_PER_DAY)
    h = slice(start_day * 24, (start_day + n_days) * 24)
    return ReferenceYear(
        day_start=year.day_start[start_day : start_day + n_days],
        utc_offset_min=year.utc_offset_min,
        p_load_kw=year.p_load_kw[m],
        q_load_kvar=year.q_load_kvar[m],
        pv_p_kw_per_kwp=year.pv_p_kw_per_kwp[m],
        pv_q_kvar_per_kwp=year.pv_q_kvar_per_kwp[m],
        price_eur_per_mwh=year.price_eur_per_mwh[h],
        hot_water_profile=year.hot_water_profile,
        hot_water_kwh_per_household_day=year.hot_water_kwh_per_household_day,
        households_per_bus=year.households_per_bus,
        gap_report=year.gap_report,
        source=year.source,
        params=year.params,
        bus_households=year.bus_households,
        pv_bus_p_kw_per_kwp=cast(np.ndarray, year.pv_bus_p_kw_per_kwp)[m],
        pv_bus_q_kvar_per_kwp=cast(np.ndarray, year.pv_bus_q_kvar_per_kwp)[m],
        pv_minute_model=year.pv_minute_model,
    )
