"""Bring-your-own data: read, validate and convert user files into a :class:`ReferenceYear`.

All file I/O of the reference data lives here. Format (also in ``docs/data.md``):

=========== ============= ======================================================================
file        resolution    columns
=========== ============= ======================================================================
load        1 to 60 min   ``timestamp``, ``bus_<n>_p_kw`` (one per bus, n = 1, 2, ...),
                          optional ``bus_<n>_q_kvar`` (else constant power factor)
pv          1 to 60 min   ``timestamp``, ``pv_p_kw_per_kwp``, optional ``pv_q_kvar_per_kwp``
price       1 hour        ``timestamp``, ``price_eur_per_mwh``
hot water   24/96/1440    ``hot_water_fraction`` (one row per hour, 15 min or minute of the day)
=========== ============= ======================================================================

* CSV (``.csv``) or Parquet (``.parquet``, ``.pq``), chosen by the file suffix.
* ``timestamp``: start of the interval, timezone-aware RFC 3339 (``2015-06-01T12:00:00+02:00`` or
  ``...Z``); in Parquet a timezone-aware timestamp column or such strings. Any offsets may be mixed
  (e.g. CET/CEST); everything is converted to the simulation's local standard time
  (``utc_offset_min``, default UTC+01:00).
* Rows must lie on the resolution grid, strictly increasing, without duplicates. Missing rows and
  empty cells are gaps: the missing-data rule (:mod:`plant_sim.inputs.gaps`) interpolates gaps under 15
  minutes and drops days with longer ones, and reports both.
* Load and PV are in kW (per bus, per kWp); load must not be negative. A column that names another
  unit (``bus_1_p_w``, ``pv_p_w_per_wp``) or none (``bus_1_p``) is refused with the expected name.
* Load and PV may be at 1, 5, 15, 30 or 60 minutes (:data:`SERIES_RESOLUTIONS_MIN`), each its own;
  coarser series become minutes by the documented disaggregation, which keeps every interval's mean
  (load: :func:`load_minutes`; PV: :func:`pv15_from_series` and the PV minute model, then each interval's
  mean again where it is shorter than 15 minutes).

Every problem found in any file is collected and raised once as
:class:`plant_sim.errors.DataValidationError` (one :class:`~plant_sim.errors.DataIssue` per file,
column and problem).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd

from plant_sim.errors import DataIssue, DataValidationError
from plant_sim.inputs.gaps import apply_gap_rule
from plant_sim.inputs.hot_water import HOT_WATER_KWH_PER_HOUSEHOLD_DAY, normalise_profile
from plant_sim.inputs.pv_minute import DEFAULT_PV_MINUTE_MODEL, USER_CLOUD_SPEED_M_PER_S
from plant_sim.inputs.year import ReferenceYear, embedded_hot_water_profile, q_from_cos_phi, side_by_side
from plant_sim.timebase import MINUTES_PER_DAY

TIME_COLUMN = "timestamp"
BUS_P_RE = re.compile(r"^bus_(\d+)_p_kw$")
BUS_Q_RE = re.compile(r"^bus_(\d+)_q_kvar$")
RFC3339_OFFSET_RE = re.compile(r"(?:Z|[+-]\d{2}:?\d{2})$", re.IGNORECASE)
#: Load and PV columns whose unit is missing or not the one expected: (pattern, expected name).
WRONG_UNIT_RES = (
    (re.compile(r"^bus_(\d+)_p(?:_(?!kw$)\w+)?$"), "bus_<n>_p_kw"),
    (re.compile(r"^bus_(\d+)_q(?:_(?!kvar$)\w+)?$"), "bus_<n>_q_kvar"),
    (re.compile(r"^pv_p(?:_(?!kw_per_kwp$)\w+)?$"), "pv_p_kw_per_kwp"),
    (re.compile(r"^pv_q(?:_(?!kvar_per_kwp$)\w+)?$"), "pv_q_kvar_per_kwp"),
    (re.compile(r"^price(?:_(?!eur_per_mwh$)\w+)?$"), "price_eur_per_mwh"),
)
#: Resolutions accepted for the load and PV files [min]; price files are hourly.
SERIES_RESOLUTIONS_MIN = (1, 5, 15, 30, 60)


def read_table(path: str | Path) -> pd.DataFrame:
    """Read a CSV or Parquet file as strings/objects (no type guessing), by suffix.

    Raises
    ------
    DataValidationError
        Unknown suffix, missing or unreadable file.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    try:
        if suffix == ".csv":
            return pd.read_csv(p, dtype=str, keep_default_na=False)
        if suffix in (".parquet", ".pq"):
            return pd.read_parquet(p)
    except (OSError, ValueError) as exc:
        raise DataValidationError([DataIssue(str(p), "", f"cannot read file: {exc}")]) from exc
    raise DataValidationError([DataIssue(str(p), "", f"unknown file type {suffix!r} (use .csv or .parquet)")])


def _parse_times(df: pd.DataFrame, file: str, issues: list[DataIssue]) -> np.ndarray | None:
    """Timestamps as integer minutes since the epoch, UTC; None if unusable (issues appended)."""
    if TIME_COLUMN not in df.columns:
        issues.append(DataIssue(file, TIME_COLUMN, "missing column"))
        return None
    col = df[TIME_COLUMN]
    if isinstance(col.dtype, pd.DatetimeTZDtype):
        t = col.dt.tz_convert("UTC")
    elif pd.api.types.is_datetime64_any_dtype(col.dtype):
        issues.append(
            DataIssue(file, TIME_COLUMN, "naive timestamps (no timezone); use RFC 3339 with offset")
        )
        return None
    else:
        s = col.astype(str).str.strip()
        naive = ~s.str.contains(RFC3339_OFFSET_RE)
        if naive.any():
            first = int(np.flatnonzero(naive.to_numpy())[0])
            issues.append(
                DataIssue(
                    file,
                    TIME_COLUMN,
                    f"naive timestamps (no timezone offset) in {int(naive.sum())} rows, "
                    f"first at row {first}: {s.iloc[first]!r}; use RFC 3339, e.g. 2015-01-01T00:00:00+01:00",
                )
            )
            return None
        t = pd.to_datetime(s, utc=True, format="ISO8601", errors="coerce")
        bad = t.isna()
        if bad.any():
            first = int(np.flatnonzero(bad.to_numpy())[0])
            issues.append(
                DataIssue(
                    file, TIME_COLUMN, f"{int(bad.sum())} unparsable timestamps, first {s.iloc[first]!r}"
                )
            )
            return None
    ns = t.to_numpy(dtype="datetime64[ns]").astype(np.int64)
    if np.any(ns % 60_000_000_000):
        issues.append(DataIssue(file, TIME_COLUMN, "wrong resolution: timestamps with seconds"))
        return None
    return ns // 60_000_000_000


def _check_grid(
    minutes: np.ndarray, res_min: int | tuple[int, ...], file: str, issues: list[DataIssue]
) -> int | None:
    """The resolution of ``minutes`` [min] (one of ``res_min``); ``None``, the problem in ``issues``."""
    allowed = (res_min,) if isinstance(res_min, int) else res_min
    ok = True
    d = np.diff(minutes)
    if np.any(d == 0):
        n = int(np.sum(d == 0))
        issues.append(DataIssue(file, TIME_COLUMN, f"duplicated time: {n} repeated timestamps"))
        ok = False
    if np.any(d < 0):
        first = int(np.flatnonzero(d < 0)[0]) + 1
        issues.append(DataIssue(file, TIME_COLUMN, f"non-monotonic time: goes backwards at row {first}"))
        ok = False
    if not ok:
        return None
    if minutes.size < 2:
        issues.append(DataIssue(file, TIME_COLUMN, "fewer than two rows"))
        return None
    step = int(np.median(d))
    if step not in allowed or np.any(minutes % step) or np.any(d % step):
        want = f"{allowed[0]} min" if len(allowed) == 1 else f"one of {', '.join(map(str, allowed))} min"
        issues.append(
            DataIssue(file, TIME_COLUMN, f"wrong resolution: expected {want}, found steps of {step} min")
        )
        return None
    return step


def _numeric(df: pd.DataFrame, col: str, file: str, issues: list[DataIssue]) -> np.ndarray:
    raw = df[col]
    if pd.api.types.is_numeric_dtype(raw.dtype):
        return raw.to_numpy(dtype=np.float64)
    s = raw.astype(str).str.strip()
    empty = s.isin(["", "nan", "NaN", "NA", "null"])
    v = pd.to_numeric(s.where(~empty, np.nan), errors="coerce")
    bad = v.isna() & ~empty
    if bad.any():
        first = int(np.flatnonzero(bad.to_numpy())[0])
        issues.append(
            DataIssue(
                file, col, f"{int(bad.sum())} non-numeric values, first {s.iloc[first]!r} at row {first}"
            )
        )
    return v.to_numpy(dtype=np.float64)


def _read_series(
    path: str | Path,
    required: list[str],
    res_min: int | tuple[int, ...],
    offset_min: int,
    issues: list[DataIssue],
    patterns: tuple[re.Pattern, ...] = (),
    optional: tuple[str, ...] = (),
    non_negative: tuple[str, ...] = (),
) -> tuple[np.ndarray | None, dict[str, np.ndarray], int]:
    """Read one time-series file: local-standard minutes of each row, the numeric columns, the resolution."""
    file = str(path)
    try:
        df = read_table(path)
    except DataValidationError as exc:
        issues.extend(exc.issues)
        return None, {}, 0
    minutes = _parse_times(df, file, issues)
    cols = [c for c in required if c in df.columns]
    for c in df.columns:
        for pat, want in WRONG_UNIT_RES:
            if pat.match(str(c)):
                issues.append(
                    DataIssue(file, str(c), f"unit missing or not supported: name the column {want}")
                )
    for c in required:
        if c not in df.columns:
            issues.append(DataIssue(file, c, "missing column"))
    for pat in patterns:
        cols += sorted(
            (c for c in df.columns if pat.match(c)),
            key=lambda c: int(cast(re.Match[str], pat.match(c)).group(1)),
        )
    cols += [c for c in optional if c in df.columns]
    values = {c: _numeric(df, c, file, issues) for c in cols}
    for c in cols:
        if any(c == n or re.match(n, c) for n in non_negative):
            neg = values[c] < 0
            if np.any(neg):
                first = int(np.flatnonzero(neg)[0])
                issues.append(
                    DataIssue(
                        file,
                        c,
                        f"negative load in {int(neg.sum())} rows, first {values[c][first]} at row {first}",
                    )
                )
    local = None if minutes is None else minutes + offset_min
    res = None if local is None else _check_grid(local, res_min, file, issues)
    if local is None or res is None:
        return None, values, 0
    return local, values, res


def _on_days(minutes: np.ndarray, values: np.ndarray, res_min: int, day0: int, n_days: int) -> np.ndarray:
    """Place values on the full-day grid (local-standard minutes), NaN where rows are missing."""
    per_day = MINUTES_PER_DAY // res_min
    out = np.full((n_days * per_day, *values.shape[1:]), np.nan)
    idx = (minutes - day0 * MINUTES_PER_DAY) // res_min
    inside = (idx >= 0) & (idx < out.shape[0])
    out[idx[inside]] = values[inside]
    return out


def read_hot_water_profile(path: str | Path) -> np.ndarray:
    """Read a daily draw shape (column ``hot_water_fraction``; 24, 96 or 1440 rows), normalised.

    Returns
    -------
    numpy.ndarray
        Minute fractions, shape (1440,), sums to 1 [-].
    """
    file = str(path)
    df = read_table(path)
    issues: list[DataIssue] = []
    if "hot_water_fraction" not in df.columns:
        raise DataValidationError([DataIssue(file, "hot_water_fraction", "missing column")])
    v = _numeric(df, "hot_water_fraction", file, issues)
    if issues:
        raise DataValidationError(issues)
    try:
        return normalise_profile(v)
    except ValueError as exc:
        raise DataValidationError([DataIssue(file, "hot_water_fraction", str(exc))]) from exc


def _checked_sites(
    site_positions_m: Sequence[np.ndarray] | None, pv_minute_model: str, n_bus: int, load_path: str | Path
) -> Sequence[np.ndarray]:
    """The rooftop positions the PV minute model uses, one (n_sites, 2) array per bus [m]; a
    :class:`DataValidationError` naming the load file when they do not fit its bus columns."""
    if site_positions_m is None and pv_minute_model != "wvm":
        site_positions_m = [np.zeros((1, 2)) for _ in range(n_bus)]  # the other models ignore positions
    if site_positions_m is None:
        if n_bus != REFERENCE_N_BUS:
            raise DataValidationError(
                [
                    DataIssue(
                        str(load_path),
                        "bus_<n>_p_kw",
                        f"{n_bus} buses: give the feeder (its rooftop positions) for the PV minute model",
                    )
                ]
            )
        site_positions_m = _reference_sites()
    if len(site_positions_m) != n_bus:
        raise DataValidationError(
            [
                DataIssue(
                    str(load_path),
                    "bus_<n>_p_kw",
                    f"{n_bus} bus columns, but the feeder has {len(site_positions_m)} load buses "
                    "(one column per bus but the slack, in the feeder's order)",
                )
            ]
        )
    return site_positions_m


def _pv_bus_minutes(
    pv_coarse: np.ndarray,
    res_pv_min: int,
    n_bus: int,
    *,
    n_kept: int,
    pv_minute_model: str,
    site_positions_m: Sequence[np.ndarray],
    cloud_speed_m_per_s: float,
    rng_pv: np.random.Generator,
    pv_path: str | Path,
) -> np.ndarray:
    """Per-bus minute PV [kW/kWp], shape (n_kept x 1440, n_bus), from the gap-filled PV file series
    ``pv_coarse`` at ``res_pv_min`` minutes (see :func:`read_user_year`)."""
    from plant_sim.inputs import pv_minute

    cloud = float(cloud_speed_m_per_s)
    pv_params = pv_minute.PvMinuteParams.default()
    try:
        if res_pv_min == 1:
            pv_bus = pv_minute.pv_minutes_from_measured(
                pv_minute_model,
                pv_coarse,
                site_positions_m,
                np.full(n_kept, cloud),
                pv_params,
                rng_pv,
            )
        else:
            pv15 = pv15_from_series(pv_coarse, res_pv_min, pv_params.ac_limit_kw_per_kwp)
            pv_bus = pv_minute.pv_minutes(
                pv_minute_model,
                pv15,
                pv_minute.clear_sky_envelope(pv15),
                site_positions_m,
                np.full(n_kept, cloud),
                pv_params,
                rng_pv,
            )
            if res_pv_min < 15:  # the model keeps the 15-minute means; each finer interval's mean too
                means = np.repeat(pv_coarse[:, None], n_bus, axis=1)
                pv_bus = pv_minute.cap_columns_keeping_means(
                    pv_minute.rescale_to_block_means(pv_bus, means, res_pv_min),
                    pv_params.ac_limit_kw_per_kwp,
                    res_pv_min,
                )
    except ValueError as exc:
        raise DataValidationError([DataIssue(str(pv_path), "pv_p_kw_per_kwp", str(exc))]) from None
    return pv_bus


def read_user_year(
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
):
    """Read, validate and gap-fill user files; see :func:`plant_sim.inputs.reference_data.load_user_year`."""

    issues: list[DataIssue] = []
    t_load, v_load, res_load_min = _read_series(
        load_path,
        [],
        SERIES_RESOLUTIONS_MIN,
        utc_offset_min,
        issues,
        patterns=(BUS_P_RE, BUS_Q_RE),
        non_negative=(BUS_P_RE.pattern,),
    )
    p_cols = [c for c in v_load if BUS_P_RE.match(c)]
    q_cols = [c for c in v_load if BUS_Q_RE.match(c)]
    if t_load is not None or v_load:
        if not p_cols:
            issues.append(DataIssue(str(load_path), "bus_<n>_p_kw", "missing column (no bus load columns)"))
        if q_cols:
            p_ids = sorted(int(cast(re.Match[str], BUS_P_RE.match(c)).group(1)) for c in p_cols)
            q_ids = sorted(int(cast(re.Match[str], BUS_Q_RE.match(c)).group(1)) for c in q_cols)
            if p_ids != q_ids:
                issues.append(
                    DataIssue(
                        str(load_path), "bus_<n>_q_kvar", "q columns must match the p columns bus for bus"
                    )
                )
    bus_households = None
    if not isinstance(households_per_bus, int | np.integer):
        bus_households = tuple(int(h) for h in households_per_bus)
        if p_cols and len(bus_households) != len(p_cols):
            issues.append(
                DataIssue(
                    str(load_path),
                    "bus_<n>_p_kw",
                    f"{len(p_cols)} bus columns, but the feeder has {len(bus_households)} load buses "
                    "(one column per bus but the slack, in the feeder's order)",
                )
            )
    t_pv, v_pv, res_pv_min = _read_series(
        pv_path,
        ["pv_p_kw_per_kwp"],
        SERIES_RESOLUTIONS_MIN,
        utc_offset_min,
        issues,
        optional=("pv_q_kvar_per_kwp",),
    )
    t_pr, v_pr, _ = _read_series(price_path, ["price_eur_per_mwh"], 60, utc_offset_min, issues)
    hw = None
    if hot_water_path is not None:
        try:
            hw = read_hot_water_profile(hot_water_path)
        except DataValidationError as exc:
            issues.extend(exc.issues)
    if issues or t_load is None or t_pv is None or t_pr is None:
        raise DataValidationError(issues or [DataIssue(str(load_path), "", "unusable input")])

    first = min(int(t.min()) for t in (t_load, t_pv, t_pr)) // MINUTES_PER_DAY
    last = max(int(t.max()) for t in (t_load, t_pv, t_pr)) // MINUTES_PER_DAY
    n_days = last - first + 1
    spans = _spans(
        {load_path: t_load, pv_path: t_pv, price_path: t_pr},
        {load_path: res_load_min, pv_path: res_pv_min, price_path: 60},
    )
    if min_days > 1:
        check_coverage(spans, min_days)
    p_load = _on_days(t_load, np.column_stack([v_load[c] for c in p_cols]), res_load_min, first, n_days)
    series = {"p_load_kw": (p_load, res_load_min)}
    if q_cols:
        series["q_load_kvar"] = (
            _on_days(t_load, np.column_stack([v_load[c] for c in q_cols]), res_load_min, first, n_days),
            res_load_min,
        )
    series["pv_p_kw_per_kwp"] = (
        _on_days(t_pv, v_pv["pv_p_kw_per_kwp"], res_pv_min, first, n_days),
        res_pv_min,
    )
    if "pv_q_kvar_per_kwp" in v_pv:
        series["pv_q_kvar_per_kwp"] = (
            _on_days(t_pv, v_pv["pv_q_kvar_per_kwp"], res_pv_min, first, n_days),
            res_pv_min,
        )
    series["price_eur_per_mwh"] = (_on_days(t_pr, v_pr["price_eur_per_mwh"], 60, first, n_days), 60)
    day_start = (np.datetime64(0, "D") + np.arange(first, last + 1)).astype("datetime64[m]")
    filled, keep, report = apply_gap_rule(series, day_start)
    if not keep.any():
        raise DataValidationError(
            [DataIssue(str(load_path), "", "no day left after the missing-data rule:\n" + report.summary())]
        )
    rng_pv = np.random.default_rng(np.random.SeedSequence([int(seed), 20150102]))
    rng_load = np.random.default_rng(np.random.SeedSequence([int(seed), 20150103]))
    n_bus = len(p_cols)
    hh_per_bus = np.asarray(bus_households if bus_households is not None else [households_per_bus] * n_bus)
    pv_coarse = filled["pv_p_kw_per_kwp"]

    def load_part() -> tuple[np.ndarray, np.ndarray]:
        p = filled["p_load_kw"]
        q_coarse = filled.get("q_load_kvar")
        if res_load_min > 1:
            p_minutes = load_minutes(p, hh_per_bus, res_load_min, rng_load)
            if q_coarse is not None:  # the measured power factor of each interval, at every minute of it
                ratio = np.divide(q_coarse, p, out=np.zeros_like(p), where=p > 0)
                q_coarse = np.where(
                    np.repeat(p > 0, res_load_min, axis=0),
                    p_minutes * np.repeat(ratio, res_load_min, axis=0),
                    np.repeat(q_coarse, res_load_min, axis=0),
                )
            p = p_minutes
        q = q_coarse if q_coarse is not None else q_from_cos_phi(p, load_cos_phi)
        return p, q

    cloud = USER_CLOUD_SPEED_M_PER_S if cloud_speed_m_per_s is None else float(cloud_speed_m_per_s)
    sites = _checked_sites(site_positions_m, pv_minute_model, n_bus, load_path)
    (p, q), pv_bus = side_by_side(
        load_part,
        lambda: _pv_bus_minutes(
            pv_coarse,
            res_pv_min,
            n_bus,
            n_kept=int(keep.sum()),
            pv_minute_model=pv_minute_model,
            site_positions_m=sites,
            cloud_speed_m_per_s=cloud,
            rng_pv=rng_pv,
            pv_path=pv_path,
        ),
    )
    pv = pv_bus.mean(axis=1)
    pv_measured = np.repeat(pv_coarse, res_pv_min)
    if "pv_q_kvar_per_kwp" in filled:
        # the measured power factor, interval by interval, at every bus; the measured Q where no P is fed in
        q_measured = np.repeat(filled["pv_q_kvar_per_kwp"], res_pv_min)
        ratio = np.divide(q_measured, pv_measured, out=np.zeros_like(pv_measured), where=pv_measured > 0)
        pv_bus_q = np.where((pv_measured > 0)[:, None], pv_bus * ratio[:, None], q_measured[:, None])
    else:
        pv_bus_q = -q_from_cos_phi(pv_bus, pv_cos_phi)
    pv_q = pv_bus_q.mean(axis=1)
    if hw is None:
        hw = embedded_hot_water_profile()
    arrays = (day_start[keep], p, q, pv, pv_q, filled["price_eur_per_mwh"], hw, pv_bus, pv_bus_q)
    for a in arrays:
        a.setflags(write=False)
    with_hh = [h for h in hh_per_bus if h > 0]
    return ReferenceYear(
        day_start=arrays[0],
        utc_offset_min=int(utc_offset_min),
        p_load_kw=p,
        q_load_kvar=q,
        pv_p_kw_per_kwp=pv,
        pv_q_kvar_per_kwp=pv_q,
        price_eur_per_mwh=arrays[5],
        hot_water_profile=hw,
        hot_water_kwh_per_household_day=float(hot_water_kwh_per_household_day),
        households_per_bus=(
            int(households_per_bus)  # type: ignore[arg-type]
            if bus_households is None
            else round(float(np.mean(with_hh or [0])))
        ),
        gap_report=report,
        source=f"user: {Path(load_path).name}, {Path(pv_path).name}, {Path(price_path).name}",
        params={
            "load_cos_phi": load_cos_phi,
            "pv_cos_phi": pv_cos_phi,
            "bus_columns": p_cols,
            "load_resolution_min": res_load_min,
            "pv_resolution_min": res_pv_min,
            "file_spans": spans,
            "pv_minute_model": pv_minute_model,
            "cloud_speed_m_per_s": cloud,
            "seed": int(seed),
        },
        pv_bus_p_kw_per_kwp=pv_bus,
        pv_bus_q_kvar_per_kwp=pv_bus_q,
        pv_minute_model=pv_minute_model,
        bus_households=bus_households,
    )


def _spans(times: dict, resolutions: dict) -> list[tuple[str, float, str, str]]:
    """Per file: its path, the days it spans (first to last interval) and its first and last date."""
    out = []
    for path, t in times.items():
        t0 = int(t.min())
        t1 = int(t.max()) + int(resolutions[path])
        d0 = str(np.datetime64(t0, "m").astype("datetime64[D]"))
        d1 = str(np.datetime64(t1 - 1, "m").astype("datetime64[D]"))
        out.append((str(path), (t1 - t0) / MINUTES_PER_DAY, d0, d1))
    return out


def check_coverage(spans: Sequence[Sequence[Any]], min_days: int) -> None:
    """Refuse files that span fewer than ``min_days`` days, each or together (``spans`` as a year's
    ``params["file_spans"]``: path, days spanned, first and last date).

    Raises
    ------
    DataValidationError
        One issue per file too short, or one naming all files when their common period is too short.
    """
    issues = [
        DataIssue(
            str(path),
            TIME_COLUMN,
            f"covers {float(days):.1f} days ({d0} to {d1}); a yearly study needs a whole year "
            f"({min_days} days)",
        )
        for path, days, d0, d1 in spans
        if float(days) < min_days
    ]
    if not issues and spans:
        first = max(np.datetime64(str(s[2]), "D") for s in spans)
        last = min(np.datetime64(str(s[3]), "D") for s in spans)
        common = int((last - first).astype(int)) + 1
        if common < min_days:
            issues.append(
                DataIssue(
                    ", ".join(str(s[0]) for s in spans),
                    TIME_COLUMN,
                    f"the files have {max(common, 0)} days in common ({first} to {last}); a yearly study "
                    f"needs a whole year ({min_days} days)",
                )
            )
    if issues:
        raise DataValidationError(issues)


def load_minutes(
    p_kw: np.ndarray, households: np.ndarray, res_min: int, rng: np.random.Generator
) -> np.ndarray:
    """One-minute load of every bus from coarser bus means, each household's minute noise independent.

    A bus with ``h`` households is disaggregated as ``h`` members of equal mean (the bus mean over ``h``)
    with the embedded households' minute variability
    (:func:`plant_sim.inputs.year.embedded_load_variability`),
    by :func:`plant_sim.inputs.disaggregation.disaggregate_group_sums`; a bus with a load but no household
    counts as one. Every interval's mean is kept exactly.

    Parameters
    ----------
    p_kw : numpy.ndarray
        Interval means per bus, shape (n_intervals, n_bus) [kW].
    households : numpy.ndarray
        Households per bus, shape (n_bus,) [-].
    res_min : int
        Interval length [min].
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray
        Shape (n_intervals * res_min, n_bus) [kW].
    """
    from plant_sim.inputs.disaggregation import disaggregate_group_sums
    from plant_sim.inputs.year import embedded_load_variability

    sigma_log, window_min = embedded_load_variability()
    members = np.maximum(np.asarray(households, dtype=np.int64), 1)
    group = np.repeat(np.arange(members.size), members)
    means = p_kw[:, group] / members[group]
    return disaggregate_group_sums(means, group, sigma_log, window_min, rng, block_min=res_min)


def pv15_from_series(pv_kw_per_kwp: np.ndarray, res_min: int, ac_limit_kw_per_kwp: float) -> np.ndarray:
    """15-minute means of a PV series at ``res_min`` minutes (5: averaged; 30, 60: the mean-preserving
    smooth curve of :func:`plant_sim.inputs.disaggregation.mean_preserving_base`, capped at the AC limit
    keeping each interval's mean) [kW/kWp], shape (n_days * 96,)."""
    from plant_sim.inputs.disaggregation import cap_keeping_means, mean_preserving_base

    x = np.asarray(pv_kw_per_kwp, dtype=np.float64)
    if res_min == 15:
        return x.copy()
    if res_min < 15:
        return x.reshape(-1, 15 // res_min).mean(axis=1)
    base = cap_keeping_means(np.maximum(mean_preserving_base(x, res_min), 0.0), ac_limit_kw_per_kwp, res_min)
    return base.reshape(-1, 15).mean(axis=1)


#: Load buses of the reference feeder (user data with this many buses may use its rooftop positions).
REFERENCE_N_BUS = 20


def _reference_sites() -> list[np.ndarray]:
    from plant_sim.grid.feeder_geometry import rooftop_positions_m
    from plant_sim.grid.feeder_io import load_reference_feeder

    return rooftop_positions_m(load_reference_feeder())


def _rfc3339(minutes_local: np.ndarray, offset_min: int) -> np.ndarray:
    h, m = divmod(abs(offset_min), 60)
    suffix = f"{'+' if offset_min >= 0 else '-'}{h:02d}:{m:02d}"
    t = minutes_local.astype("datetime64[m]").astype("datetime64[s]").astype(str)
    return np.char.add(t, suffix)


def write_user_files(ry, directory: str | Path, fmt: str = "csv") -> dict[str, Path]:
    """Write a year in the bring-your-own format (inverse of :func:`read_user_year`).

    Parameters
    ----------
    ry : ReferenceYear
        The year to export.
    directory : str or pathlib.Path
        Target directory (created).
    fmt : str
        ``"csv"`` or ``"parquet"``.

    Returns
    -------
    dict[str, pathlib.Path]
        Paths of the ``load``, ``pv``, ``price`` and ``hot_water`` files.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    ts_min = _rfc3339(ry.minute_times, ry.utc_offset_min)
    ts_h = _rfc3339(ry.hour_times, ry.utc_offset_min)
    load = {TIME_COLUMN: ts_min}
    for j in range(ry.n_bus):
        load[f"bus_{j + 1:02d}_p_kw"] = ry.p_load_kw[:, j]
    for j in range(ry.n_bus):
        load[f"bus_{j + 1:02d}_q_kvar"] = ry.q_load_kvar[:, j]
    frames = {
        "load": pd.DataFrame(load),
        "pv": pd.DataFrame(
            {
                TIME_COLUMN: ts_min,
                "pv_p_kw_per_kwp": ry.pv_p_kw_per_kwp,
                "pv_q_kvar_per_kwp": ry.pv_q_kvar_per_kwp,
            }
        ),
        "price": pd.DataFrame({TIME_COLUMN: ts_h, "price_eur_per_mwh": ry.price_eur_per_mwh}),
        "hot_water": pd.DataFrame({"hot_water_fraction": ry.hot_water_profile}),
    }
    out = {}
    for name, df in frames.items():
        path = d / f"{name}.{'csv' if fmt == 'csv' else 'parquet'}"
        if fmt == "csv":
            df.to_csv(path, index=False)
        else:
            df.to_parquet(path, index=False)
        out[name] = path
    return out
