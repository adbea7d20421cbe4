"""Missing-data rule of the paper (II.B), pure numpy.

Gaps (runs of NaN) shorter than ``max_gap_min`` minutes (default 15) are linearly interpolated; a day
that contains any part of a gap of ``max_gap_min`` or more consecutive minutes, in any series, is
dropped from the simulation.

Decisions where the paper is silent:

* A run of NaN that crosses midnight is one gap; if it is long enough, *every* day it touches is
  dropped (each of them has missing data that cannot be interpolated).
* A short gap at the very start or end of a series has a neighbour on one side only; it is filled with
  that neighbour's value (constant extrapolation).
* Series may have different resolutions: a run of ``n`` missing samples at ``dt_min`` minutes counts as
  ``n * dt_min`` missing minutes. So one missing hourly price is a 60-minute gap and drops its day, one
  missing 15-minute load value is a 15-minute gap and drops its day.
* Short gaps are filled in every series, including on days that are dropped for another reason; the
  report counts only the filled samples on kept days.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plant_sim.timebase import MINUTES_PER_DAY

MAX_GAP_MIN = 15


@dataclass(frozen=True)
class DroppedDay:
    """One day removed by the gap rule.

    Attributes
    ----------
    date : numpy.datetime64
        Local-standard-time date of the day [datetime64[D]].
    reasons : tuple of str
        Human-readable reasons, one per offending gap, e.g.
        ``"price_eur_per_mwh: 60 consecutive missing minutes from 2015-08-30T23:00"``.
    """

    date: np.datetime64
    reasons: tuple[str, ...]


@dataclass(frozen=True)
class GapReport:
    """What the gap rule did.

    Attributes
    ----------
    filled_samples : dict[str, int]
        Per series, number of samples filled by interpolation on kept days [-].
    filled_minutes : dict[str, int]
        Per series, the same expressed in minutes (samples times the series resolution) [min].
    dropped_days : tuple of DroppedDay
        Days removed, in time order, with the reasons.
    n_days_in : int
        Number of days before the rule was applied.
    """

    filled_samples: dict[str, int] = field(default_factory=dict)
    filled_minutes: dict[str, int] = field(default_factory=dict)
    dropped_days: tuple[DroppedDay, ...] = ()
    n_days_in: int = 0

    @property
    def dropped_dates(self) -> np.ndarray:
        """Dates of the dropped days, shape (n_dropped,) [datetime64[D]]."""
        return np.array([d.date for d in self.dropped_days], dtype="datetime64[D]")

    @property
    def n_dropped(self) -> int:
        """Number of dropped days [-]."""
        return len(self.dropped_days)

    def summary(self) -> str:
        """One-paragraph plain-text summary."""
        filled = ", ".join(f"{k}: {v} min" for k, v in self.filled_minutes.items() if v) or "nothing"
        lines = [f"gap rule: {self.n_days_in} days in, {self.n_dropped} dropped; interpolated {filled}"]
        for d in self.dropped_days:
            lines.append(f"  dropped {d.date}: " + "; ".join(d.reasons))
        return "\n".join(lines)


def nan_runs(is_nan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start index and length of every run of ``True``.

    Parameters
    ----------
    is_nan : numpy.ndarray
        Boolean mask, shape (n,).

    Returns
    -------
    starts, lengths : numpy.ndarray
        Integer arrays of shape (n_runs,): first index and number of samples of each run.
    """
    m = np.asarray(is_nan, dtype=bool).ravel()
    if m.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    d = np.diff(np.concatenate(([0], m.view(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return starts.astype(np.int64), (ends - starts).astype(np.int64)


def interpolate_short_gaps(x: np.ndarray, max_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Linearly interpolate runs of NaN shorter than ``max_samples`` samples, column by column.

    Parameters
    ----------
    x : numpy.ndarray
        Series, shape (n,) or (n, k). Not modified.
    max_samples : int
        Runs of this many samples or more are left as NaN [-].

    Returns
    -------
    filled : numpy.ndarray
        Copy of ``x`` (float64) with the short runs filled, same shape.
    filled_mask : numpy.ndarray
        Boolean, same shape: which samples were filled.
    """
    y = np.array(x, dtype=np.float64, copy=True)
    two_d = y.ndim == 2
    cols = y if two_d else y[:, None]
    filled = np.zeros(cols.shape, dtype=bool)
    n = cols.shape[0]
    for j in range(cols.shape[1]):
        c = cols[:, j]
        nan = np.isnan(c)
        if not nan.any():
            continue
        starts, lengths = nan_runs(nan)
        short = lengths < max_samples
        if not short.any() or nan.all():
            continue
        sel = np.zeros(n, dtype=bool)
        for s, ln in zip(starts[short], lengths[short], strict=True):
            sel[s : s + ln] = True
        good = np.flatnonzero(~nan)
        # np.interp extrapolates with the end values: constant fill at the very start/end.
        c[sel] = np.interp(np.flatnonzero(sel), good, c[good])
        filled[:, j] = sel
    return (cols if two_d else cols[:, 0]), (filled if two_d else filled[:, 0])


def apply_gap_rule(
    series: dict[str, tuple[np.ndarray, int]],
    day_start: np.ndarray,
    max_gap_min: int = MAX_GAP_MIN,
) -> tuple[dict[str, np.ndarray], np.ndarray, GapReport]:
    """Apply the missing-data rule to several series on the same calendar.

    Parameters
    ----------
    series : dict[str, tuple[numpy.ndarray, int]]
        Per series name, ``(values, dt_min)``: values of shape (n_days * 1440 / dt_min,) or
        (n_days * 1440 / dt_min, k), NaN where missing, at a resolution of ``dt_min`` minutes
        (a divisor of 1440) [min].
    day_start : numpy.ndarray
        Midnight of each day, shape (n_days,) [datetime64[m]].
    max_gap_min : int
        Gaps of this length or more drop their days; shorter gaps are interpolated [min].

    Returns
    -------
    filled : dict[str, numpy.ndarray]
        Per series, the values of the KEPT days only, short gaps interpolated, days concatenated
        in time order (float64).
    keep_day : numpy.ndarray
        Boolean, shape (n_days,): which days are kept.
    report : GapReport
        What was filled (on kept days) and which days were dropped and why.
    """
    day_start = np.asarray(day_start).astype("datetime64[m]")
    n_days = day_start.shape[0]
    keep = np.ones(n_days, dtype=bool)
    reasons: dict[int, list[str]] = {}
    filled_all: dict[str, tuple[np.ndarray, np.ndarray, int]] = {}
    for name, (values, dt_min) in series.items():
        if MINUTES_PER_DAY % dt_min:
            raise ValueError(f"{name}: resolution {dt_min} min does not divide a day")
        per_day = MINUTES_PER_DAY // dt_min
        v = np.asarray(values, dtype=np.float64)
        if v.shape[0] != n_days * per_day:
            raise ValueError(f"{name}: {v.shape[0]} samples, expected {n_days * per_day}")
        max_samples = -(-max_gap_min // dt_min)  # ceil: runs of >= max_gap_min minutes
        nan2 = np.isnan(v) if v.ndim == 2 else np.isnan(v)[:, None]
        for j in range(nan2.shape[1]):
            if not nan2[:, j].any():
                continue
            starts, lengths = nan_runs(nan2[:, j])
            for s, ln in zip(starts, lengths, strict=True):
                if ln < max_samples:
                    continue
                first_day, last_day = s // per_day, (s + ln - 1) // per_day
                t0 = day_start[first_day] + np.timedelta64(int(s % per_day) * dt_min, "m")
                col = f"[{j}]" if v.ndim == 2 else ""
                why = f"{name}{col}: {ln * dt_min} consecutive missing minutes from {t0}"
                for d in range(first_day, last_day + 1):
                    keep[d] = False
                    reasons.setdefault(d, []).append(why)
        f, fmask = interpolate_short_gaps(v, max_samples)
        filled_all[name] = (f, fmask, dt_min)

    out: dict[str, np.ndarray] = {}
    filled_samples: dict[str, int] = {}
    filled_minutes: dict[str, int] = {}
    for name, (f, fmask, dt_min) in filled_all.items():
        per_day = MINUTES_PER_DAY // dt_min
        rows = np.repeat(keep, per_day)
        out[name] = f[rows]
        n_f = int(fmask[rows].sum())
        filled_samples[name] = n_f
        filled_minutes[name] = n_f * dt_min
    dropped = tuple(
        DroppedDay(day_start[d].astype("datetime64[D]"), tuple(dict.fromkeys(reasons[d])))
        for d in sorted(reasons)
    )
    report = GapReport(filled_samples, filled_minutes, dropped, n_days)
    return out, keep, report
