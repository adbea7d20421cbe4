"""Electric water heater (EWH) physics at minute resolution, vectorised over heaters (paper II.C).

The state of charge ``soc_kwh`` of a heater is the usable heat stored in its tank [kWh], between 0 (cold)
and ``capacity_kwh`` (full). Each minute ``k`` of length ``dt`` the heater receives the commanded on/off
state ``on_cmd``, its households draw ``draw_kwh``, and the tank evolves as::

    soc[k+1] = soc[k] + e_heat[k] - draw[k] + unmet[k]

with the heating energy ``e_heat`` decided by the heater's own thermostat:

1. commanded on: ``e_heat = p_rated_kw * dt``;
2. full tank: if that would take the SoC above ``capacity_kwh``, the thermostat stops the element within
   the minute, ``e_heat = capacity_kwh - soc + draw`` (so the SoC ends exactly at the capacity; the energy
   actually consumed is what is reported);
3. safety thermostat: if the SoC would fall below ``soc_min_kwh`` (default 0) with the element off, the
   thermostat switches the element on for that minute at rated power (again limited by rule 2), whatever
   the command; such minutes are reported as ``forced_on``. The plant never lets the water go cold;
4. unmet demand: if even then the SoC would go below zero (a draw larger than the stored heat plus one
   minute of rated power), the SoC stays at zero and the missing energy is reported as ``unmet_kwh``
   (``unmet_hot_water_kwh`` of the closed loop, zero in the reference runs).

So ``soc_end - soc_start = sum(e_heat) - sum(draw) + sum(unmet)`` exactly (up to rounding), and the SoC
stays in ``[0, capacity_kwh]``. A minute with ``e_heat > 0`` counts as "on"; commanded states are applied
except in the full-tank (rule 2) and safety (rule 3) minutes. See ``docs/ewh.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from plant_sim.timebase import MINUTES_PER_DAY

#: Hot-water demand over the year: ``flat`` (every day the same energy) or ``seasonal`` (the energy to heat
#: the same volume from the seasonal mains temperature,
#: :func:`plant_sim.inputs.hot_water.seasonal_demand_factors`).
HOT_WATER_SEASONS = ("flat", "seasonal")


@dataclass(frozen=True)
class EwhParams:
    """Parameters of the reference EWHs (one per load bus).

    Attributes
    ----------
    p_rated_kw : rated electric power of one heater [kW]. Default 4.5.
    households_per_heater : households served by one heater [-]. Default 10.
    demand_kwh_per_household_day : average hot-water energy per household and day [kWh]. Default 1.03.
    storage_h : storage capacity as hours of the heater's average demand [h]. Default 24.
    soc_init_low_frac, soc_init_high_frac : range of the uniformly random initial SoC as fractions of the
        capacity [-]. Defaults 0.2 and 0.8.
    soc_min_kwh : SoC below which the safety thermostat switches the element on [kWh]. Default 0.
    hot_water_season : how the daily demand varies over the year, one of :data:`HOT_WATER_SEASONS`:
        ``flat`` (default: every day ``demand_kwh_per_household_day``) or ``seasonal`` (that mean,
        scaled day by day by :func:`plant_sim.inputs.hot_water.seasonal_demand_factors`).
    comfort_floor_frac : the closed loop's thermostat comfort floor as a share of each tank [-]: below it
        a heater switches itself on whatever the command (counted as ``forced_on_minutes``). Default 0
        (only an empty tank does).
    """

    p_rated_kw: float = 4.5
    households_per_heater: int = 10
    demand_kwh_per_household_day: float = 1.03
    storage_h: float = 24.0
    soc_init_low_frac: float = 0.2
    soc_init_high_frac: float = 0.8
    soc_min_kwh: float = 0.0
    hot_water_season: str = "flat"
    comfort_floor_frac: float = 0.0

    def __post_init__(self) -> None:
        problems = []
        if not (isinstance(self.comfort_floor_frac, int | float) and 0.0 <= self.comfort_floor_frac < 1.0):
            problems.append(f"comfort_floor_frac must be in [0, 1), got {self.comfort_floor_frac!r}")
        if self.hot_water_season not in HOT_WATER_SEASONS:
            problems.append(
                f"hot_water_season must be one of {list(HOT_WATER_SEASONS)}, got {self.hot_water_season!r}"
            )
        for name in ("p_rated_kw", "demand_kwh_per_household_day", "storage_h", "soc_min_kwh"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                problems.append(f"{name} must be a finite number >= 0, got {value!r}")
        if not isinstance(self.households_per_heater, int) or self.households_per_heater < 0:
            problems.append(
                f"households_per_heater must be an integer >= 0, got {self.households_per_heater!r}"
            )
        if not 0.0 <= self.soc_init_low_frac <= self.soc_init_high_frac <= 1.0:
            problems.append(
                "need 0 <= soc_init_low_frac <= soc_init_high_frac <= 1, got "
                f"{self.soc_init_low_frac}, {self.soc_init_high_frac}"
            )
        if problems:
            raise ValueError("; ".join(problems))
        if self.soc_min_kwh > self.capacity_kwh:
            raise ValueError(f"soc_min_kwh ({self.soc_min_kwh}) exceeds the capacity ({self.capacity_kwh})")

    @property
    def demand_kwh_per_day(self) -> float:
        """Average hot-water energy of one heater per day [kWh] (10.3 by default)."""
        return self.households_per_heater * self.demand_kwh_per_household_day

    @property
    def capacity_kwh(self) -> float:
        """Storage capacity of one heater [kWh] (10.3 by default)."""
        return self.demand_kwh_per_day * (self.storage_h / 24.0)


DEFAULT_EWH_PARAMS = EwhParams()


def ewh_capacity_kwh(demand_kwh_per_day: float | np.ndarray, storage_h: float = 24.0) -> float | np.ndarray:
    """Storage capacity as ``storage_h`` hours of the average demand.

    Parameters
    ----------
    demand_kwh_per_day : average hot-water energy per day, scalar or shape (n,) [kWh].
    storage_h : hours of average demand the tank holds [h].

    Returns
    -------
    float or numpy.ndarray
        Capacity [kWh], same shape as ``demand_kwh_per_day``.
    """
    return demand_kwh_per_day * (storage_h / 24.0)


def initial_soc_kwh(
    capacity_kwh: np.ndarray,
    rng: np.random.Generator | int,
    low_frac: float = DEFAULT_EWH_PARAMS.soc_init_low_frac,
    high_frac: float = DEFAULT_EWH_PARAMS.soc_init_high_frac,
) -> np.ndarray:
    """Random initial SoC, uniform in ``[low_frac, high_frac]`` of each heater's capacity.

    Parameters
    ----------
    capacity_kwh : storage capacity per heater, shape (n,) [kWh].
    rng : a generator, or a seed for :func:`numpy.random.default_rng`.
    low_frac, high_frac : bounds as fractions of the capacity [-].

    Returns
    -------
    numpy.ndarray
        Initial SoC per heater, shape (n,) [kWh].
    """
    if not 0.0 <= low_frac <= high_frac <= 1.0:
        raise ValueError(f"need 0 <= low_frac <= high_frac <= 1, got {low_frac}, {high_frac}")
    cap = np.asarray(capacity_kwh, dtype=float)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    return cap * gen.uniform(low_frac, high_frac, size=cap.shape)


def _check_profile(profile_frac_1min: np.ndarray) -> np.ndarray:
    prof = np.asarray(profile_frac_1min, dtype=float)
    if prof.shape != (MINUTES_PER_DAY,) or not np.all(np.isfinite(prof)) or np.any(prof < 0):
        raise ValueError("profile_frac_1min must be 1440 finite values >= 0")
    if not math.isclose(float(prof.sum()), 1.0, rel_tol=0.0, abs_tol=1e-9):
        raise ValueError(f"profile_frac_1min must sum to 1, sums to {prof.sum():.12g}")
    return prof


def draw_kwh_1min(profile_frac_1min: np.ndarray, demand_kwh_per_day: float | np.ndarray) -> np.ndarray:
    """Hot-water draws per minute of one day.

    Parameters
    ----------
    profile_frac_1min : share of the daily draw per minute, shape (1440,) [-], summing to 1.
    demand_kwh_per_day : daily demand, scalar or per heater shape (n,) [kWh].

    Returns
    -------
    numpy.ndarray
        Shape (1440,) for a scalar demand or (1440, n) [kWh per minute].
    """
    prof = _check_profile(profile_frac_1min)
    demand = np.asarray(demand_kwh_per_day, dtype=float)
    if np.any(demand < 0) or not np.all(np.isfinite(demand)):
        raise ValueError("demand_kwh_per_day must be finite and >= 0")
    return prof * demand if demand.ndim == 0 else prof[:, None] * demand[None, :]


def draw_kwh_per_step(
    profile_frac_1min: np.ndarray, demand_kwh_per_day: float | np.ndarray, dt_min: int = 10
) -> np.ndarray:
    """Hot-water draw energy per controller step (the controller's draw forecast).

    Parameters
    ----------
    profile_frac_1min : share of the daily draw per minute, shape (1440,) [-], summing to 1.
    demand_kwh_per_day : daily demand, scalar or per heater shape (n,) [kWh].
    dt_min : controller step [min], divides 1440.

    Returns
    -------
    numpy.ndarray
        Draw energy summed over each step, shape (1440 // dt_min,) or (1440 // dt_min, n) [kWh]; it sums to
        the daily demand.
    """
    if not isinstance(dt_min, int) or dt_min <= 0 or MINUTES_PER_DAY % dt_min:
        raise ValueError(f"dt_min must be a positive integer dividing 1440, got {dt_min!r}")
    minute = draw_kwh_1min(profile_frac_1min, demand_kwh_per_day)
    n = MINUTES_PER_DAY // dt_min
    return minute.reshape((n, dt_min, *minute.shape[1:])).sum(axis=1)


def steps_to_minutes(on_steps: np.ndarray, dt_min: int = 10) -> np.ndarray:
    """Hold commanded step states over the minutes of each step.

    Parameters
    ----------
    on_steps : commanded on/off per step, shape (k,) or (k, n) [bool].
    dt_min : step length [min].

    Returns
    -------
    numpy.ndarray
        Shape (k * dt_min,) or (k * dt_min, n) [bool].
    """
    return np.repeat(np.asarray(on_steps, dtype=bool), dt_min, axis=0)


@dataclass(frozen=True)
class EwhStepResult:
    """Outcome of :func:`ewh_step` over ``m`` minutes for ``n`` heaters.

    Attributes
    ----------
    soc_kwh : SoC at the start of every minute and at the end of the last, shape (m + 1, n) [kWh].
    p_kw : mean electric power per minute, shape (m, n) [kW].
    e_kwh : electric energy consumed per minute, shape (m, n) [kWh].
    on : element energised during the minute (``e_kwh > 0``), shape (m, n) [bool].
    forced_on : commanded off but switched on by the safety thermostat, shape (m, n) [bool].
    unmet_kwh : hot-water energy not delivered, shape (m, n) [kWh].
    """

    soc_kwh: np.ndarray
    p_kw: np.ndarray
    e_kwh: np.ndarray
    on: np.ndarray
    forced_on: np.ndarray
    unmet_kwh: np.ndarray

    @property
    def soc_end_kwh(self) -> np.ndarray:
        """SoC after the last minute, shape (n,) [kWh]."""
        return self.soc_kwh[-1]

    @property
    def forced_on_minutes(self) -> np.ndarray:
        """Number of forced-on minutes per heater, shape (n,) [-]."""
        return self.forced_on.sum(axis=0)

    @property
    def unmet_hot_water_kwh(self) -> np.ndarray:
        """Unmet hot-water energy per heater, shape (n,) [kWh]."""
        return self.unmet_kwh.sum(axis=0)


def _prepare(
    soc_kwh: np.ndarray,
    on_cmd: np.ndarray,
    draw_kwh: np.ndarray,
    capacity_kwh: float | np.ndarray,
    p_rated_kw: float | np.ndarray,
    soc_min_kwh: float | np.ndarray,
    dt_min: float,
) -> tuple[np.ndarray, ...]:
    soc = np.atleast_1d(np.asarray(soc_kwh, dtype=float))
    if soc.ndim != 1:
        raise ValueError(f"soc_kwh must have shape (n,), got {soc.shape}")
    n = soc.shape[0]
    cmd = np.asarray(on_cmd, dtype=bool)
    draw = np.asarray(draw_kwh, dtype=float)
    if cmd.ndim == 1 and n == 1 and cmd.shape[0] != 1:
        cmd = cmd[:, None]
    if draw.ndim == 1 and n == 1 and draw.shape[0] != 1:
        draw = draw[:, None]
    if cmd.ndim != 2 or cmd.shape[1] != n:
        raise ValueError(f"on_cmd must have shape (minutes, {n}), got {cmd.shape}")
    if draw.shape != cmd.shape:
        raise ValueError(f"draw_kwh must have shape {cmd.shape}, got {draw.shape}")
    if not np.all(np.isfinite(draw)) or np.any(draw < 0):
        raise ValueError("draw_kwh must be finite and >= 0")
    if not math.isfinite(dt_min) or dt_min <= 0:
        raise ValueError(f"dt_min must be > 0, got {dt_min!r}")
    cap = np.broadcast_to(np.asarray(capacity_kwh, dtype=float), (n,))
    p_rated = np.broadcast_to(np.asarray(p_rated_kw, dtype=float), (n,))
    soc_min = np.broadcast_to(np.asarray(soc_min_kwh, dtype=float), (n,))
    if (
        not np.all(np.isfinite(cap))
        or np.any(cap < 0)
        or np.any(p_rated < 0)
        or not np.all(np.isfinite(p_rated))
    ):
        raise ValueError("capacity_kwh and p_rated_kw must be finite and >= 0")
    if np.any(soc_min < 0) or np.any(soc_min > cap):
        raise ValueError("soc_min_kwh must lie in [0, capacity_kwh]")
    if not np.all(np.isfinite(soc)) or np.any(soc < 0) or np.any(soc > cap):
        raise ValueError("soc_kwh must lie in [0, capacity_kwh]")
    return soc, cmd, draw, cap, p_rated * (dt_min / 60.0), soc_min


def ewh_step(
    soc_kwh: np.ndarray,
    on_cmd: np.ndarray,
    draw_kwh: np.ndarray,
    capacity_kwh: float | np.ndarray = DEFAULT_EWH_PARAMS.capacity_kwh,
    p_rated_kw: float | np.ndarray = DEFAULT_EWH_PARAMS.p_rated_kw,
    soc_min_kwh: float | np.ndarray = DEFAULT_EWH_PARAMS.soc_min_kwh,
    dt_min: float = 1.0,
) -> EwhStepResult:
    """Advance ``n`` heaters by ``m`` minutes (one minute, an hour, a day) under the module's rules.

    Parameters
    ----------
    soc_kwh : SoC at the start, shape (n,) [kWh], within ``[0, capacity_kwh]``.
    on_cmd : commanded on/off state per minute, shape (m, n) [bool].
    draw_kwh : hot-water draw per minute, shape (m, n) [kWh].
    capacity_kwh : storage capacity, scalar or shape (n,) [kWh].
    p_rated_kw : rated electric power, scalar or shape (n,) [kW].
    soc_min_kwh : SoC below which the safety thermostat switches on, scalar or shape (n,) [kWh].
    dt_min : length of one time step of the arrays [min]. Default 1.

    Returns
    -------
    EwhStepResult
        SoC trajectory, power, energy, applied states, forced-on minutes and unmet energy.
    """
    soc, cmd, draw, cap, e_rated, soc_min = _prepare(
        soc_kwh, on_cmd, draw_kwh, capacity_kwh, p_rated_kw, soc_min_kwh, dt_min
    )
    e_cmd = np.where(cmd, e_rated, 0.0)
    # Fast path: where the commanded trajectory never leaves [soc_min, cap], no thermostat rule acts and the
    # sequential sums (np.cumsum accumulates in order) equal the minute-by-minute loop exactly. Only the
    # heaters with an event go through the loop, from their first event minute on.
    traj = np.cumsum(np.concatenate([soc[None, :], e_cmd - draw], axis=0), axis=0)
    event = (traj[1:] > cap) | (traj[1:] < soc_min)
    cols = np.flatnonzero(event.any(axis=0))
    result = _result(traj, e_cmd, cmd & (e_cmd > 0), np.zeros_like(cmd), np.zeros_like(draw), dt_min)
    if cols.size == 0:
        return result
    k0 = int(np.argmax(event[:, cols].any(axis=1)))
    sub = _ewh_step_runs(
        traj[k0, cols], cmd[k0:, cols], draw[k0:, cols], cap[cols], e_rated[cols], soc_min[cols], dt_min
    )
    result.soc_kwh[k0:, cols] = sub.soc_kwh
    result.p_kw[k0:, cols] = sub.p_kw
    result.e_kwh[k0:, cols] = sub.e_kwh
    result.on[k0:, cols] = sub.on
    result.forced_on[k0:, cols] = sub.forced_on
    result.unmet_kwh[k0:, cols] = sub.unmet_kwh
    return result


def _ewh_step_runs(
    soc: np.ndarray,
    cmd: np.ndarray,
    draw: np.ndarray,
    cap: np.ndarray,
    e_rated: np.ndarray,
    soc_min: np.ndarray,
    dt_min: float,
) -> EwhStepResult:
    """The rules of :func:`heater_minute`, solved per heater and run of constant command.

    While commanded on, ``soc[k+1] = min(cap, soc[k] + e_rated - draw[k])``, a clipped cumulative sum whose
    closed form is ``soc[k] = T[k] + min(0, min_{i<=k} (cap - T[i]))`` with ``T`` the unclipped sums from
    the run's start. While off, ``soc`` falls by the draws. Runs in which the safety thermostat or an
    unmet draw would act (SoC below ``soc_min`` or below 0) are stepped minute by minute instead. Equal to
    :func:`_ewh_step_loop` to rounding (about 1e-15 kWh).
    """
    m, n = cmd.shape
    traj = np.empty((m + 1, n))
    traj[0] = soc
    e_heat = np.zeros((m, n))
    forced = np.zeros((m, n), dtype=bool)
    unmet = np.zeros((m, n))
    for j in range(n):
        c, d = cmd[:, j], draw[:, j]
        edges = np.flatnonzero(c[1:] != c[:-1]) + 1
        s = float(soc[j])
        starts, stops = [0, *edges.tolist()], [*edges.tolist(), m]
        for a, b in zip(starts, stops, strict=True):
            dd = d[a:b]
            steps = np.empty(b - a + 1)
            steps[0] = s
            if c[a]:
                np.subtract(e_rated[j], dd, out=steps[1:])
                t = np.cumsum(steps)[1:]
                val = np.minimum(t + np.minimum(0.0, np.minimum.accumulate(cap[j] - t)), cap[j])
                ok = val.min() >= 0.0
            else:
                np.negative(dd, out=steps[1:])
                val = np.cumsum(steps)[1:]
                ok = val.min() >= soc_min[j]
            if ok:
                traj[a + 1 : b + 1, j] = val
                if c[a]:
                    prev = traj[a:b, j]
                    e_heat[a:b, j] = np.clip(val - prev + dd, 0.0, e_rated[j])
                s = float(val[-1])
                continue
            sub = _ewh_step_loop(
                np.array([s]),
                c[a:b, None],
                dd[:, None],
                cap[j : j + 1],
                e_rated[j : j + 1],
                soc_min[j : j + 1],
                dt_min,
            )
            traj[a + 1 : b + 1, j] = sub.soc_kwh[1:, 0]
            e_heat[a:b, j] = sub.e_kwh[:, 0]
            forced[a:b, j] = sub.forced_on[:, 0]
            unmet[a:b, j] = sub.unmet_kwh[:, 0]
            s = float(sub.soc_kwh[-1, 0])
    return _result(traj, e_heat, e_heat > 0.0, forced, unmet, dt_min)


def _ewh_step_loop(
    soc: np.ndarray,
    cmd: np.ndarray,
    draw: np.ndarray,
    cap: np.ndarray,
    e_rated: np.ndarray,
    soc_min: np.ndarray,
    dt_min: float,
) -> EwhStepResult:
    m, n = cmd.shape
    traj = np.empty((m + 1, n))
    traj[0] = soc
    e_heat = np.where(cmd, e_rated, 0.0)
    forced = np.zeros((m, n), dtype=bool)
    unmet = np.zeros((m, n))
    s = soc.copy()
    for k in range(m):
        e, s_new, forced[k], unmet[k] = heater_minute(s, cmd[k], e_heat[k], draw[k], cap, e_rated, soc_min)
        e_heat[k] = e
        traj[k + 1] = s_new
        s = s_new
    return _result(traj, e_heat, e_heat > 0.0, forced, unmet, dt_min)


def heater_minute(
    soc_kwh: np.ndarray,
    on: np.ndarray,
    e_on_kwh: np.ndarray,
    draw_kwh: np.ndarray,
    capacity_kwh: np.ndarray,
    e_rated_kwh: np.ndarray,
    soc_min_kwh: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One time step of ``n`` heaters under the module's rules, without input checks (inner loops).

    Parameters
    ----------
    soc_kwh : SoC at the start, shape (n,) [kWh].
    on : applied on/off state, shape (n,) [bool].
    e_on_kwh : energy of the step where on (``e_rated_kwh`` where on, 0 where off), shape (n,) [kWh].
    draw_kwh : draw in the step, shape (n,) [kWh].
    capacity_kwh, e_rated_kwh, soc_min_kwh : per heater, shape (n,) [kWh] (``e_rated_kwh``: rated power
        times the step length).

    Returns
    -------
    (e_kwh, soc_end_kwh, forced_on, unmet_kwh)
        Energy consumed, SoC at the end, safety-thermostat flag and unmet draw, each shape (n,).
    """
    s, e, d, cap = soc_kwh, e_on_kwh, draw_kwh, capacity_kwh
    s_new = s + (e - d)
    full = s_new > cap
    if full.any():
        e = np.where(full, np.maximum(cap - s + d, 0.0), e)
        s_new = np.where(full, cap, s_new)
    low = (s_new < soc_min_kwh) & ~on
    if low.any():
        e = np.where(low, np.minimum(e_rated_kwh, np.maximum(cap - s + d, 0.0)), e)
        s_new = np.where(low, np.minimum(s + (e - d), cap), s_new)
    short = s_new < 0.0
    unmet = np.where(short, -s_new, 0.0) if short.any() else np.zeros_like(s_new)
    if short.any():
        s_new = np.where(short, 0.0, s_new)
    return e, s_new, low, unmet


def _result(
    traj: np.ndarray,
    e_kwh: np.ndarray,
    on: np.ndarray,
    forced: np.ndarray,
    unmet: np.ndarray,
    dt_min: float,
) -> EwhStepResult:
    return EwhStepResult(
        soc_kwh=traj,
        p_kw=e_kwh * (60.0 / dt_min),
        e_kwh=e_kwh.copy(),
        on=on,
        forced_on=forced,
        unmet_kwh=unmet,
    )


#: Study fields that size the heaters (task scenario fields, ``Settings.closed_loop``), and the
#: :class:`EwhParams` field each sets.
EWH_SIZE_FIELDS = {
    "ewh_demand_kwh_per_household_day": "demand_kwh_per_household_day",
    "ewh_p_rated_kw": "p_rated_kw",
    "ewh_storage_h": "storage_h",
}


#: Every study field of the heaters: their size (:data:`EWH_SIZE_FIELDS`) and the hot-water season.
EWH_FIELDS = {**EWH_SIZE_FIELDS, "ewh_hot_water_season": "hot_water_season"}


def ewh_params_from_fields(fields: Mapping[str, Any]) -> EwhParams:
    """The :class:`EwhParams` that the :data:`EWH_FIELDS` among ``fields`` set (the rest default)."""
    kw: dict[str, Any] = {f: float(fields[k]) for k, f in EWH_SIZE_FIELDS.items() if k in fields}
    if "ewh_hot_water_season" in fields:
        kw["hot_water_season"] = str(fields["ewh_hot_water_season"])
    return EwhParams(**kw)
