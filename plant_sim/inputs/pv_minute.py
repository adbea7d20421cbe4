"""One-minute PV per kWp for every bus of a feeder from 15-minute means (pure numpy).

Three models (:data:`PV_MINUTE_MODELS`), all keeping every 15-minute mean of every bus exactly,
non-negative and never above the AC limit:

``interpolated``
    The smooth mean-preserving base (:func:`plant_sim.inputs.disaggregation.mean_preserving_base`), the same
    at every bus: no minute variability at all (a lower bound).
``point_sensor``
    One realisation of the point-sensor noise (:func:`plant_sim.inputs.disaggregation.disaggregate` with the
    spread ``sigma(kc)`` of :class:`PvMinuteParams`), the same at every bus: every rooftop sees one
    pyranometer's minute spikes in lockstep (an upper bound).
``wvm`` (default, :data:`DEFAULT_PV_MINUTE_MODEL`)
    Every bus its own series with the geographic smoothing of the wavelet variability model (WVM,
    Lave, Kleissl and Stein, IEEE TSTE 2013): ``n_bus`` independent point-sensor realisations ``x_k``
    give the fluctuations ``f_k = x_k - base``; each is split into the WVM's top-hat wavelet modes
    (:func:`wavelet_modes`, the decomposition of :func:`pvlib.scaling.wvm`, timescales ``s_j`` = 1, 2,
    4, ... 64 min); per mode ``j`` and day ``d`` the realisations are mixed,
    ``f_i,j = sum_k L[i, k] f_k,j`` with ``L L^T = B_j,d``, where ``B_j,d[i, i']`` is the mean over the
    rooftop sites ``h`` of bus ``i`` and ``h'`` of bus ``i'`` of the WVM correlation
    ``exp(-|x_h - x_h'| / (A_d s_j))`` (WVM eq. 5) with ``A_d = v_d / 2`` (Lave and Kleissl, Solar
    Energy 2013; ``v_d`` the day's cloud speed, :func:`read_cloud_speed`). As in
    :func:`pvlib.scaling.wvm` the approximation mode (timescales above 64 min) is not smoothed: it is
    fully correlated between buses. Then ``x_i = max(base + f_i, 0)`` is rescaled block by block to the
    15-minute means and limited to the AC rating keeping the means.

Each bus of the ``wvm`` model varies like the average of its rooftops (within-bus smoothing), two
buses are correlated per timescale as the WVM says, and the feeder sum is smoothed as
:func:`pvlib.scaling.wvm` predicts for all rooftop positions.

The noise parameters (:class:`PvMinuteParams`, ``plant_sim/data/pv_minute_params.json``) are fitted to
BSRN Payerne one-minute irradiance by ``scripts/fit_pv_minute_variability.py`` (:func:`fit_pv_noise`);
the daily cloud speed (``plant_sim/data/cloud_speed_2015.csv``) is built by
``scripts/build_cloud_speed.py``. Sources and validation: ``docs/data.md``.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from plant_sim import DATA_DIR
from plant_sim.inputs.disaggregation import (
    BLOCK_MIN,
    _rescale_blocks,
    cap_keeping_means,
    disaggregate,
    mean_preserving_base,
)
from plant_sim.timebase import MINUTES_PER_DAY

PV_MINUTE_MODELS = ("wvm", "point_sensor", "interpolated")
"""Names of the minute models, see the module docstring."""
DEFAULT_PV_MINUTE_MODEL = "wvm"
"""The model used unless another is asked for."""

BLOCKS_PER_DAY = MINUTES_PER_DAY // BLOCK_MIN
DT_S = 60.0
"""Time step of the minute series [s]."""
PARAMS_FILE = DATA_DIR / "pv_minute_params.json"
CLOUD_SPEED_FILE = DATA_DIR / "cloud_speed_2015.csv"
#: Cloud speed for bring-your-own data, which has no wind: the median of the embedded 2015 days [m/s].
USER_CLOUD_SPEED_M_PER_S = 6.92
#: days processed together when mixing (bounds the memory of the wavelet modes)
_CHUNK_DAYS = 32
#: a day is mixed in parts of 240 minutes: each matrix product (240 x n_bus) @ (n_bus x n_bus) is then
#: small enough for OpenBLAS to run it on one thread (multi-threaded small products are up to 50 times
#: slower on a loaded machine); the result does not depend on it
_DAY_PARTS = 6


# ------------------------------------------------------------------------------------------------
# parameters
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PvMinuteParams:
    """Parameters of the point-sensor noise and of the output limits.

    Attributes
    ----------
    kc_knots : tuple of float
        Clear-sky-index knots of the spread table, strictly increasing [-].
    sigma_log_knots : tuple of float
        Log-normal spread of the minute fluctuation at each knot, ``>= 0`` [-]; piecewise linear in
        between, constant beyond the first and last knot.
    window_min : int
        Correlation window of the fluctuation (boxcar of
        :func:`plant_sim.inputs.disaggregation.smoothed_normal`) [min].
    ac_limit_kw_per_kwp : float
        Inverter AC rating per kWp; no minute exceeds it [kW/kWp].
    clear_sky_night_kw_per_kwp : float
        Clear-sky power below which a block counts as night (clear-sky index 0) [kW/kWp].
    source : str
        Where the table comes from (free text).
    """

    kc_knots: tuple[float, ...]
    sigma_log_knots: tuple[float, ...]
    window_min: int
    ac_limit_kw_per_kwp: float = 1.0
    clear_sky_night_kw_per_kwp: float = 0.01
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        kc = np.asarray(self.kc_knots, dtype=np.float64)
        sg = np.asarray(self.sigma_log_knots, dtype=np.float64)
        if kc.ndim != 1 or kc.size < 1 or sg.shape != kc.shape:
            raise ValueError(
                f"kc_knots and sigma_log_knots must be 1-D of equal non-zero length, got {kc.shape} "
                f"and {sg.shape}"
            )
        if not (np.all(np.isfinite(kc)) and np.all(np.diff(kc) > 0.0)):
            raise ValueError(f"kc_knots must be finite and strictly increasing, got {kc.tolist()}")
        if not (np.all(np.isfinite(sg)) and np.all(sg >= 0.0)):
            raise ValueError(f"sigma_log_knots must be finite and >= 0, got {sg.tolist()}")
        if int(self.window_min) != self.window_min or self.window_min < 1:
            raise ValueError(f"window_min must be an integer >= 1, got {self.window_min!r}")
        if not (np.isfinite(self.ac_limit_kw_per_kwp) and self.ac_limit_kw_per_kwp > 0.0):
            raise ValueError(f"ac_limit_kw_per_kwp must be positive, got {self.ac_limit_kw_per_kwp!r}")
        if not (np.isfinite(self.clear_sky_night_kw_per_kwp) and self.clear_sky_night_kw_per_kwp >= 0.0):
            raise ValueError(
                f"clear_sky_night_kw_per_kwp must be >= 0, got {self.clear_sky_night_kw_per_kwp!r}"
            )
        object.__setattr__(self, "kc_knots", tuple(float(v) for v in kc))
        object.__setattr__(self, "sigma_log_knots", tuple(float(v) for v in sg))
        object.__setattr__(self, "window_min", int(self.window_min))

    @classmethod
    def default(cls, path: str | Path | None = None) -> PvMinuteParams:
        """The fitted parameters of ``plant_sim/data/pv_minute_params.json`` (or ``path``)."""
        return _params_from_file(str(Path(path).resolve() if path is not None else PARAMS_FILE))

    def sigma_log(self, clear_sky_index: np.ndarray) -> np.ndarray:
        """Spread of the minute fluctuation at the given 15-minute clear-sky index.

        Parameters
        ----------
        clear_sky_index : numpy.ndarray
            15-minute clear-sky index, any shape, NaN counts as 0 [-].

        Returns
        -------
        numpy.ndarray
            Same shape [-].
        """
        kc = np.nan_to_num(np.asarray(clear_sky_index, dtype=np.float64), nan=0.0)
        return np.interp(kc, self.kc_knots, self.sigma_log_knots)


@lru_cache(maxsize=4)
def _params_from_file(path: str) -> PvMinuteParams:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(
            f"PV minute parameters not found: {p} (run scripts/fit_pv_minute_variability.py)"
        )
    d = json.loads(p.read_text())
    fit = d["fit"]
    return PvMinuteParams(
        kc_knots=tuple(fit["kc_knots"]),
        sigma_log_knots=tuple(fit["sigma_log_knots"]),
        window_min=int(fit["window_min"]),
        source=f"{p.name}: {d['source']['description']}",
    )


# ------------------------------------------------------------------------------------------------
# cloud speed
# ------------------------------------------------------------------------------------------------


@lru_cache(maxsize=4)
def _cloud_speed_table(path: str) -> dict[str, float]:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"cloud speed file not found: {p} (run scripts/build_cloud_speed.py)")
    with p.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or set(rows[0]) != {"date", "cloud_speed_m_per_s"}:
        raise ValueError(f"{p}: expected the columns 'date' and 'cloud_speed_m_per_s'")
    return {r["date"]: float(r["cloud_speed_m_per_s"]) for r in rows}


def read_cloud_speed(day_start: np.ndarray, path: str | Path | None = None) -> np.ndarray:
    """Daily cloud speed for the given days from ``plant_sim/data/cloud_speed_2015.csv`` (or ``path``).

    Parameters
    ----------
    day_start : numpy.ndarray
        Local-standard-time midnight (or date) of each day, shape (n_days,) [datetime64].
    path : str or pathlib.Path, optional
        CSV with the columns ``date`` (ISO ``YYYY-MM-DD``) and ``cloud_speed_m_per_s``.

    Returns
    -------
    numpy.ndarray
        Cloud speed per day, shape (n_days,) [m/s].

    Raises
    ------
    FileNotFoundError
        If the file is missing.
    ValueError
        If any day is not in the file (the message lists them).
    """
    table = _cloud_speed_table(str(Path(path).resolve() if path is not None else CLOUD_SPEED_FILE))
    dates = [str(d) for d in np.asarray(day_start).astype("datetime64[D]")]
    missing = [d for d in dates if d not in table]
    if missing:
        shown = ", ".join(missing[:5]) + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
        raise ValueError(f"cloud speed missing for {len(missing)} day(s): {shown}")
    return np.array([table[d] for d in dates], dtype=np.float64)


# ------------------------------------------------------------------------------------------------
# WVM pieces
# ------------------------------------------------------------------------------------------------


def wvm_timescales_s(dt_s: float = DT_S) -> np.ndarray:
    """Timescales of the WVM wavelet modes as in :func:`pvlib.scaling.wvm` [s], shape (n_modes,).

    ``dt * 2**j`` for ``j = 0 .. 12 - ceil(log2 dt)``; for ``dt = 60 s`` that is 1, 2, 4, ... 64 min.
    """
    n = int(13 - np.ceil(np.log(dt_s) / np.log(2)))
    return dt_s * 2.0 ** np.arange(n)


def wavelet_modes(x: np.ndarray, dt_s: float = DT_S) -> tuple[np.ndarray, np.ndarray]:
    """Top-hat wavelet modes of the WVM, column by column (the decomposition of :func:`pvlib.scaling.wvm`).

    Mode ``j < n - 1`` is the difference of the centred moving averages over ``2**j`` and ``2**(j+1)``
    samples, the last mode the moving average over ``2**(n-1)`` samples; the modes sum to ``x``. The
    series is extended by mirror symmetry at both ends, as pvlib does. This is the same arithmetic as
    ``pvlib.scaling.wvm(x[:, k], ..., dt=dt_s)[1]`` (tested to rounding), vectorised over columns with
    moving sums doubled level by level.

    Parameters
    ----------
    x : numpy.ndarray
        Series, shape (T,) or (T, k), ``T >= 2**(n-1)``.
    dt_s : float
        Time step [s].

    Returns
    -------
    modes : numpy.ndarray
        Shape (n_modes, T) or (n_modes, T, k), same unit as ``x``.
    timescales_s : numpy.ndarray
        Shape (n_modes,) [s].
    """
    a = np.asarray(x, dtype=np.float64)
    one_d = a.ndim == 1
    a2 = a[:, None] if one_d else a
    ts = wvm_timescales_s(dt_s)
    n_modes = ts.size
    t_len = a2.shape[0]
    w_max = 2 ** (n_modes - 1)
    pad = w_max
    if t_len < pad:
        raise ValueError(f"series too short for the wavelet modes: {t_len} < {pad} samples")
    xp = np.pad(a2, ((pad, pad), (0, 0)), mode="symmetric")
    means = [a2]
    s = xp  # moving sums over w samples: s[q] = xp[q : q + w].sum()
    w = 1
    for _ in range(1, n_modes):
        s = s[:-w] + s[w:]
        w *= 2
        # pvlib: centred rolling mean over [t - w/2, t + w/2 - 1], then shifted by one sample
        start = pad + 1 - w // 2
        means.append(s[start : start + t_len] / w)
    modes = np.empty((n_modes, *a2.shape))
    for j in range(n_modes - 1):
        np.subtract(means[j], means[j + 1], out=modes[j])
    modes[-1] = means[-1]
    return (modes[:, :, 0] if one_d else modes), ts


def _site_arrays(site_positions_m: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """All sites stacked, shape (N, 2) [m], and the first row of each bus in them, shape (n_bus,)."""
    pos = np.concatenate([np.asarray(p, dtype=np.float64) for p in site_positions_m], axis=0)
    n_sites = np.array([len(p) for p in site_positions_m])
    return pos, np.concatenate(([0], np.cumsum(n_sites)[:-1]))


def wvm_bus_correlation(
    site_positions_m: Sequence[np.ndarray], cloud_speed_m_per_s: np.ndarray, timescales_s: np.ndarray
) -> np.ndarray:
    """WVM covariance of the bus-average fluctuations per day and mode, per unit point-sensor variance.

    ``B[d, j, i, i'] = mean_{h in bus i, h' in bus i'} exp(-|x_h - x_h'| / (A_d s_j))``, ``A_d = v_d / 2``
    (WVM eq. 5 with Lave and Kleissl's A); the last mode (the approximation) is 1 everywhere, as in
    :func:`pvlib.scaling.wvm`.

    Parameters
    ----------
    site_positions_m : sequence of numpy.ndarray
        Rooftop positions of each bus, each of shape (n_sites_i, 2) [m].
    cloud_speed_m_per_s : numpy.ndarray
        Cloud speed per day, shape (n_days,) [m/s].
    timescales_s : numpy.ndarray
        Mode timescales, shape (n_modes,) [s].

    Returns
    -------
    numpy.ndarray
        Shape (n_days, n_modes, n_bus, n_bus) [-].
    """
    pos, first = _site_arrays(site_positions_m)
    n_sites = np.diff(np.r_[first, pos.shape[0]])
    pair_count = n_sites[:, None] * n_sites[None, :]
    dist = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(axis=-1))
    v = np.asarray(cloud_speed_m_per_s, dtype=np.float64)
    ts = np.asarray(timescales_s, dtype=np.float64)
    n_bus = first.size
    out = np.ones((v.size, ts.size, n_bus, n_bus))
    e = np.empty((ts.size - 1, *dist.shape))
    for d in range(v.size):  # one (n_modes, N, N) block per day: bounded memory
        e[0] = np.exp(-dist / ((v[d] / 2.0) * ts[0]))
        for j in range(1, ts.size - 1):
            # exp(-r / (A s_j)) from the previous mode by a power (s doubles: a square root)
            q = ts[j - 1] / ts[j]
            e[j] = np.sqrt(e[j - 1]) if q == 0.5 else e[j - 1] ** q
        # block sums over the sites of each pair of buses (no BLAS: small products thrash its threads)
        sums = np.add.reduceat(np.add.reduceat(e, first, axis=1), first, axis=2)
        out[d, :-1] = sums / pair_count
    return out


def symmetric_sqrt(b: np.ndarray) -> np.ndarray:
    """Symmetric square root ``L = V sqrt(max(lambda, 0)) V^T`` of symmetric matrices, ``L L^T = B``.

    Parameters
    ----------
    b : numpy.ndarray
        Symmetric positive semi-definite matrices, shape (..., n, n).

    Returns
    -------
    numpy.ndarray
        Same shape.
    """
    lam, vec = np.linalg.eigh(b)
    return (vec * np.sqrt(np.clip(lam, 0.0, None))[..., None, :]) @ np.swapaxes(vec, -1, -2)


def mix_wvm(
    fluct: np.ndarray,
    site_positions_m: Sequence[np.ndarray],
    cloud_speed_m_per_s: np.ndarray,
) -> np.ndarray:
    """Mix independent fluctuation series across buses, mode by mode, to the WVM correlation.

    Parameters
    ----------
    fluct : numpy.ndarray
        Independent, identically distributed fluctuations, one column per bus,
        shape (n_days * 1440, n_bus) [kW/kWp].
    site_positions_m : sequence of numpy.ndarray
        Rooftop positions of each bus, each (n_sites_i, 2) [m].
    cloud_speed_m_per_s : numpy.ndarray
        Cloud speed per day, shape (n_days,) [m/s].

    Returns
    -------
    numpy.ndarray
        Mixed fluctuations ``f_i = sum_j L_j,d f_j``, shape (n_days * 1440, n_bus) [kW/kWp].
    """
    f = np.asarray(fluct, dtype=np.float64)
    n_t, n_bus = f.shape
    n_days = n_t // MINUTES_PER_DAY
    ts = wvm_timescales_s(DT_S)
    # one mixing matrix per distinct cloud speed (a user year has one speed on every day)
    speeds, day_speed = np.unique(np.asarray(cloud_speed_m_per_s, dtype=np.float64), return_inverse=True)
    lmat = symmetric_sqrt(wvm_bus_correlation(site_positions_m, speeds, ts))
    ltr = np.swapaxes(lmat, -1, -2)  # (speed, J, k, i): f_mixed[t, i] = sum_k f[t, k] L[i, k]
    pad = int(2 ** (ts.size - 1))
    out = np.empty_like(f)
    for d0 in range(0, n_days, _CHUNK_DAYS):
        d1 = min(d0 + _CHUNK_DAYS, n_days)
        t0, t1 = d0 * MINUTES_PER_DAY, d1 * MINUTES_PER_DAY
        # real neighbours as margin (the modes need 2**(n-1) samples each side); mirror only at the ends
        lo, hi = max(t0 - pad, 0), min(t1 + pad, n_t)
        modes, _ = wavelet_modes(f[lo:hi], DT_S)
        modes = modes[:, t0 - lo : t0 - lo + (t1 - t0)].reshape(ts.size, d1 - d0, MINUTES_PER_DAY, n_bus)
        acc = np.zeros((d1 - d0, _DAY_PARTS, MINUTES_PER_DAY // _DAY_PARTS, n_bus))
        for j in range(ts.size):
            part = modes[j].reshape(d1 - d0, _DAY_PARTS, -1, n_bus)
            acc += part @ ltr[day_speed[d0:d1], j, None]
        out[t0:t1] = acc.reshape(-1, n_bus)
    return out


# ------------------------------------------------------------------------------------------------
# block helpers
# ------------------------------------------------------------------------------------------------


def rescale_to_block_means(x_min: np.ndarray, means: np.ndarray, block_min: int = BLOCK_MIN) -> np.ndarray:
    """Multiply each block of each column so that its mean equals ``means`` (flat where it was zero).

    Parameters
    ----------
    x_min : numpy.ndarray
        Non-negative minute values, shape (n_blocks * block_min, k).
    means : numpy.ndarray
        Target block means, shape (n_blocks, k).
    block_min : int
        Samples per block [-].

    Returns
    -------
    numpy.ndarray
        Shape (n_blocks * block_min, k).
    """
    return _rescale_blocks(np.asarray(x_min, dtype=np.float64), np.asarray(means, np.float64), block_min)


def cap_columns_keeping_means(x_min: np.ndarray, cap: float, block_min: int = BLOCK_MIN) -> np.ndarray:
    """:func:`plant_sim.inputs.disaggregation.cap_keeping_means` applied to every column of (T, k).

    Only the blocks with a minute above ``cap`` are touched (the others are unchanged by it).

    Parameters
    ----------
    x_min : numpy.ndarray
        Minute values, shape (n_blocks * block_min, k) [kW/kWp].
    cap : float
        Upper limit [kW/kWp].
    block_min : int
        Minutes per block [-].

    Returns
    -------
    numpy.ndarray
        A new array of the same shape.
    """
    x = np.array(x_min, dtype=np.float64)
    xb = x.reshape(-1, block_min, x.shape[1])
    b, k = np.nonzero(xb.max(axis=1) > cap)
    if b.size:
        xb[b, :, k] = cap_keeping_means(xb[b, :, k].ravel(), cap, block_min).reshape(b.size, block_min)
    return x


def clear_sky_index(
    pv15_kw_per_kwp: np.ndarray, clear_sky15_kw_per_kwp: np.ndarray, night_kw_per_kwp: float
) -> np.ndarray:
    """15-minute clear-sky index ``P / P_clear``, 0 where ``P_clear <= night_kw_per_kwp`` [-]."""
    pv = np.asarray(pv15_kw_per_kwp, dtype=np.float64)
    cs = np.asarray(clear_sky15_kw_per_kwp, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(cs > night_kw_per_kwp, pv / cs, 0.0)


#: Half width of the window over which :func:`clear_sky_envelope` takes each slot's highest value [days].
CLEAR_SKY_ENVELOPE_HALF_DAYS = 15


def clear_sky_envelope(
    pv15_kw_per_kwp: np.ndarray, half_window_days: int = CLEAR_SKY_ENVELOPE_HALF_DAYS
) -> np.ndarray:
    """Empirical clear-sky PV of a 15-minute series: each slot's highest value within a window of days.

    For data without a site or a clear-sky model (a user's coarse PV file): the clear-sky power of
    slot ``s`` of day ``d`` is the largest ``pv15`` of slot ``s`` over days ``d - half_window_days ..
    d + half_window_days`` (fewer at the ends of the series), the usual envelope of a PV record that
    has at least one clear day a month. It is what :func:`clear_sky_index` divides by.

    Parameters
    ----------
    pv15_kw_per_kwp : numpy.ndarray
        15-minute means of whole days, shape (n_days * 96,) [kW/kWp].
    half_window_days : int
        Days on each side [-].

    Returns
    -------
    numpy.ndarray
        Same shape [kW/kWp], at least ``pv15_kw_per_kwp`` everywhere.
    """
    x = np.asarray(pv15_kw_per_kwp, dtype=np.float64).reshape(-1, BLOCKS_PER_DAY)
    n = x.shape[0]
    out = np.empty_like(x)
    for d in range(n):
        out[d] = x[max(0, d - half_window_days) : d + half_window_days + 1].max(axis=0)
    return out.ravel()


def _block_spread_correction(window_min: int, block_min: int = BLOCK_MIN) -> float:
    """Expected within-block share of the variance of a unit boxcar-averaged noise (triangular rho)."""
    lag = np.abs(np.arange(block_min)[:, None] - np.arange(block_min)[None, :])
    rho = np.clip(1.0 - lag / float(window_min), 0.0, None)
    return float(1.0 - rho.mean())


def measured_block_sigma(
    pv_min_kw_per_kwp: np.ndarray, window_min: int, block_min: int = BLOCK_MIN
) -> np.ndarray:
    """Model spread of each 15-minute block measured from one-minute data (method of moments per block).

    The within-block standard deviation of ``log(x / base)`` (``base`` the mean-preserving base of the
    block means, demeaned per block, positive minutes only, at least 3 per block), divided by the
    square root of the within-block share of the variance of the model's boxcar noise over
    ``window_min`` minutes, ``1 - mean_{a,b} rho(|a - b|)``. Blocks with fewer than 3 usable minutes
    get 0.

    Parameters
    ----------
    pv_min_kw_per_kwp : numpy.ndarray
        Measured minutes, shape (n_blocks * block_min,) [kW/kWp].
    window_min : int
        Correlation window of the model noise [min].
    block_min : int
        Minutes per block [-].

    Returns
    -------
    numpy.ndarray
        Spread per block, shape (n_blocks,) [-].
    """
    x = np.asarray(pv_min_kw_per_kwp, dtype=np.float64).reshape(-1, block_min)
    base = mean_preserving_base(x.mean(axis=1), block_min).reshape(-1, block_min)
    ok = (x > 0.0) & (base > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(ok, np.log(np.where(ok, x, 1.0) / np.where(ok, base, 1.0)), 0.0)
    n = ok.sum(axis=1)
    n_safe = np.maximum(n, 1)
    mean_r = r.sum(axis=1) / n_safe
    var = np.where(ok, (r - mean_r[:, None]) ** 2, 0.0).sum(axis=1) / n_safe
    sig = np.sqrt(var / _block_spread_correction(window_min, block_min))
    return np.where(n >= 3, sig, 0.0)


# ------------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------------


def _check_model(model: str) -> None:
    if model not in PV_MINUTE_MODELS:
        raise ValueError(f"model must be one of {', '.join(PV_MINUTE_MODELS)}; got {model!r}")


def _check_common(
    site_positions_m: Sequence[np.ndarray],
    cloud_speed_m_per_s: np.ndarray,
    n_days: int,
    params: PvMinuteParams,
    rng: np.random.Generator,
) -> tuple[list[np.ndarray], np.ndarray]:
    if not isinstance(params, PvMinuteParams):
        raise TypeError(f"params must be a PvMinuteParams, got {type(params).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if isinstance(site_positions_m, np.ndarray) and site_positions_m.ndim == 2:
        raise ValueError("site_positions_m must be a sequence of (n_sites_i, 2) arrays, one per bus")
    sites = [np.asarray(p, dtype=np.float64) for p in site_positions_m]
    if not sites:
        raise ValueError("site_positions_m must hold at least one bus")
    for i, p in enumerate(sites):
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1:
            raise ValueError(
                f"site_positions_m[{i}] must have shape (n_sites, 2) with n_sites >= 1, got {p.shape}"
            )
        if not np.all(np.isfinite(p)):
            raise ValueError(f"site_positions_m[{i}] must be finite")
    v = np.asarray(cloud_speed_m_per_s, dtype=np.float64)
    if v.shape != (n_days,):
        raise ValueError(f"cloud_speed_m_per_s must have shape ({n_days},) (one per day), got {v.shape}")
    if not (np.all(np.isfinite(v)) and np.all(v > 0.0)):
        raise ValueError("cloud_speed_m_per_s must be finite and positive")
    return sites, v


def _check_series(name: str, x: np.ndarray, unit: int, unit_name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1 or a.size == 0 or a.size % unit:
        raise ValueError(f"{name} must be 1-D with a whole number of days ({unit_name}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite (no NaN)")
    if np.any(a < 0.0):
        raise ValueError(f"{name} must be >= 0")
    return a


def _check_limit(name: str, x: np.ndarray, params: PvMinuteParams) -> None:
    if np.any(x > params.ac_limit_kw_per_kwp * (1.0 + 1e-12)):
        raise ValueError(
            f"{name} exceeds params.ac_limit_kw_per_kwp = {params.ac_limit_kw_per_kwp} kW/kWp "
            f"(max {float(x.max()):.6g}); pass PvMinuteParams with the inverter's rating"
        )


# ------------------------------------------------------------------------------------------------
# main entries
# ------------------------------------------------------------------------------------------------


def _wvm_from_sigma(
    pv15: np.ndarray,
    base: np.ndarray,
    sigma_b: np.ndarray,
    sites: list[np.ndarray],
    v: np.ndarray,
    params: PvMinuteParams,
    rng: np.random.Generator,
) -> np.ndarray:
    n_bus = len(sites)
    means = np.repeat(pv15[:, None], n_bus, axis=1)
    x = disaggregate(means, np.repeat(sigma_b[:, None], n_bus, axis=1), params.window_min, rng)
    x -= base[:, None]  # independent fluctuations f_k
    f = mix_wvm(x, sites, v)
    del x
    f += base[:, None]
    np.maximum(f, 0.0, out=f)
    y = rescale_to_block_means(f, means)
    return cap_columns_keeping_means(y, params.ac_limit_kw_per_kwp)


def _same_at_every_bus(x: np.ndarray, n_bus: int) -> np.ndarray:
    return np.repeat(x[:, None], n_bus, axis=1)


def pv_minutes(
    model: str,
    pv15_kw_per_kwp: np.ndarray,
    clear_sky15_kw_per_kwp: np.ndarray,
    site_positions_m: Sequence[np.ndarray],
    cloud_speed_m_per_s: np.ndarray,
    params: PvMinuteParams,
    rng: np.random.Generator,
) -> np.ndarray:
    """One-minute PV per kWp of every bus from 15-minute means (models in the module docstring).

    Parameters
    ----------
    model : str
        One of :data:`PV_MINUTE_MODELS`.
    pv15_kw_per_kwp : numpy.ndarray
        15-minute mean PV power per kWp, whole days, shape (n_blocks,) with ``n_blocks = 96 * n_days``,
        ``0 <= pv15 <= params.ac_limit_kw_per_kwp`` [kW/kWp].
    clear_sky15_kw_per_kwp : numpy.ndarray
        Clear-sky PV power per kWp of the same blocks, shape (n_blocks,) [kW/kWp].
    site_positions_m : sequence of numpy.ndarray
        Rooftop positions of each bus (one entry per bus, in column order), each of shape
        (n_sites_i, 2) [m] (see :func:`plant_sim.grid.feeder_geometry.rooftop_positions_m`).
    cloud_speed_m_per_s : numpy.ndarray
        Cloud speed of each day, shape (n_days,) [m/s] (:func:`read_cloud_speed`).
    params : PvMinuteParams
        Noise table, window and AC limit (:meth:`PvMinuteParams.default`).
    rng : numpy.random.Generator
        Source of randomness (seeded by the caller); ``interpolated`` draws nothing.

    Returns
    -------
    numpy.ndarray
        Shape (n_blocks * 15, n_bus) [kW/kWp]; every 15-minute mean of every column equals
        ``pv15_kw_per_kwp``, values in ``[0, params.ac_limit_kw_per_kwp]``.

    Raises
    ------
    ValueError
        Unknown model (the message names the allowed ones) or invalid input (the message names it).
    """
    _check_model(model)
    pv15 = _check_series("pv15_kw_per_kwp", pv15_kw_per_kwp, BLOCKS_PER_DAY, "96 blocks a day")
    cs15 = _check_series("clear_sky15_kw_per_kwp", clear_sky15_kw_per_kwp, BLOCKS_PER_DAY, "96 blocks a day")
    if cs15.shape != pv15.shape:
        raise ValueError(
            f"clear_sky15_kw_per_kwp must have the shape of pv15_kw_per_kwp {pv15.shape}, got {cs15.shape}"
        )
    n_days = pv15.size // BLOCKS_PER_DAY
    sites, v = _check_common(site_positions_m, cloud_speed_m_per_s, n_days, params, rng)
    _check_limit("pv15_kw_per_kwp", pv15, params)
    n_bus = len(sites)
    if model == "interpolated":
        base = cap_keeping_means(mean_preserving_base(pv15), params.ac_limit_kw_per_kwp)
        return _same_at_every_bus(base, n_bus)
    sigma_b = params.sigma_log(clear_sky_index(pv15, cs15, params.clear_sky_night_kw_per_kwp))
    if model == "point_sensor":
        x = cap_keeping_means(disaggregate(pv15, sigma_b, params.window_min, rng), params.ac_limit_kw_per_kwp)
        return _same_at_every_bus(x, n_bus)
    return _wvm_from_sigma(pv15, mean_preserving_base(pv15), sigma_b, sites, v, params, rng)


def pv_minutes_from_measured(
    model: str,
    pv_min_kw_per_kwp: np.ndarray,
    site_positions_m: Sequence[np.ndarray],
    cloud_speed_m_per_s: np.ndarray,
    params: PvMinuteParams,
    rng: np.random.Generator,
) -> np.ndarray:
    """One-minute PV per kWp of every bus from ONE measured one-minute series (bring your own data).

    ``point_sensor``: the measured minutes at every bus. ``interpolated``: the mean-preserving base of
    their 15-minute means. ``wvm``: that base plus the WVM mixing of ``n_bus`` independent realisations
    of the point-sensor noise whose spread in each block is measured from the series itself
    (:func:`measured_block_sigma`; ``params.window_min`` as correlation window, no clear sky needed).

    Parameters
    ----------
    model : str
        One of :data:`PV_MINUTE_MODELS`.
    pv_min_kw_per_kwp : numpy.ndarray
        Measured minutes, whole days, shape (n_days * 1440,),
        ``0 <= x <= params.ac_limit_kw_per_kwp`` [kW/kWp].
    site_positions_m : sequence of numpy.ndarray
        Rooftop positions of each bus, each (n_sites_i, 2) [m].
    cloud_speed_m_per_s : numpy.ndarray
        Cloud speed of each day, shape (n_days,) [m/s].
    params : PvMinuteParams
        Window and AC limit (the spread table is not used).
    rng : numpy.random.Generator
        Source of randomness (only ``wvm`` draws).

    Returns
    -------
    numpy.ndarray
        Shape (n_days * 1440, n_bus) [kW/kWp]; every 15-minute mean of every column equals that of
        the measured series.
    """
    _check_model(model)
    x = _check_series("pv_min_kw_per_kwp", pv_min_kw_per_kwp, MINUTES_PER_DAY, "1440 minutes a day")
    n_days = x.size // MINUTES_PER_DAY
    sites, v = _check_common(site_positions_m, cloud_speed_m_per_s, n_days, params, rng)
    _check_limit("pv_min_kw_per_kwp", x, params)
    n_bus = len(sites)
    if model == "point_sensor":
        return _same_at_every_bus(x, n_bus)
    pv15 = x.reshape(-1, BLOCK_MIN).mean(axis=1)
    base = mean_preserving_base(pv15)
    if model == "interpolated":
        return _same_at_every_bus(cap_keeping_means(base, params.ac_limit_kw_per_kwp), n_bus)
    sigma_b = measured_block_sigma(x, params.window_min)
    return _wvm_from_sigma(pv15, base, sigma_b, sites, v, params, rng)


# ------------------------------------------------------------------------------------------------
# statistics
# ------------------------------------------------------------------------------------------------


def _ten_minute_excess(x: np.ndarray) -> np.ndarray:
    """Per day, the largest minute above the mean of its 10-minute step, shape (n_days,) [kW/kWp]."""
    steps = x.reshape(-1, 10)
    ex = (steps - steps.mean(axis=1, keepdims=True)).max(axis=1)
    return ex.reshape(-1, MINUTES_PER_DAY // 10).max(axis=1)


#: Quantile of the step spikes that :func:`spike_margin_kw_per_kwp` returns by default [-].
SPIKE_MARGIN_QUANTILE = 0.99


def spike_margin_kw_per_kwp(
    pv_min_kw_per_kwp: np.ndarray, quantile: float = SPIKE_MARGIN_QUANTILE, step_min: int = 10
) -> float:
    """A spike margin from minute PV: a quantile of (largest minute - mean) per step, at steps with PV.

    Every column (bus) and every ``step_min``-minute step (aligned to midnight) whose mean is positive
    gives one spike ``max - mean`` [kW/kWp]; the ``quantile`` of all of them is returned (0 without a step
    with PV). ``mean + margin x kWp`` then bounds the step's largest minute at that share of the steps.

    Parameters
    ----------
    pv_min_kw_per_kwp : minute PV per kWp, whole steps, shape (T,) or (T, n_bus) [kW/kWp].
    quantile : in [0, 1] [-].
    step_min : controller step [min], divides T.
    """
    x = np.asarray(pv_min_kw_per_kwp, dtype=np.float64)
    x = x.reshape(x.shape[0], -1)
    if x.shape[0] == 0 or x.shape[0] % step_min:
        raise ValueError(f"pv_min_kw_per_kwp must have a multiple of {step_min} rows, got {x.shape[0]}")
    if not 0.0 <= quantile <= 1.0:
        raise ValueError(f"quantile must be in [0, 1], got {quantile}")
    steps = x.reshape(-1, step_min, x.shape[1])
    mean = steps.mean(axis=1)
    spike = steps.max(axis=1) - mean
    with_pv = spike[mean > 0.0]
    return float(np.quantile(with_pv, quantile)) if with_pv.size else 0.0


def minute_stats(pv_min_kw_per_kwp: np.ndarray, bus: int = 0, ac_limit_kw_per_kwp: float = 1.0) -> dict:
    """Minute-variability statistics of one bus and of the feeder mean.

    Ramps are ``|x[t] - x[t-1]|`` over daylight minutes only: pairs of minutes whose 15-minute blocks
    both have a positive feeder-mean PV. The 10-minute excess is, per day, the largest minute above
    the mean of its 10-minute step (the controller's step, aligned to midnight).

    Parameters
    ----------
    pv_min_kw_per_kwp : numpy.ndarray
        Minute PV per kWp, whole days, shape (n_days * 1440, n_bus) [kW/kWp].
    bus : int
        Column of the single bus [-].
    ac_limit_kw_per_kwp : float
        AC limit; a minute counts as at the limit within 1e-9 of it [kW/kWp].

    Returns
    -------
    dict
        ``bus_ramp_p50/p99/max_kw_per_kwp``, ``feeder_ramp_p50/p99/max_kw_per_kwp``,
        ``bus_excess_10min_median_day_kw_per_kwp``, ``bus_excess_10min_max_kw_per_kwp``, the same for
        ``feeder``, ``bus_days_at_ac_limit``, ``feeder_days_at_ac_limit``, ``n_days``,
        ``feeder_to_bus_ramp_p99_ratio`` and ``feeder_smoother_than_bus`` (ratio below 1).
    """
    x = np.asarray(pv_min_kw_per_kwp, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] == 0 or x.shape[0] % MINUTES_PER_DAY:
        raise ValueError(f"pv_min_kw_per_kwp must have shape (n_days * 1440, n_bus), got {x.shape}")
    if not 0 <= bus < x.shape[1]:
        raise ValueError(f"bus must be in 0..{x.shape[1] - 1}, got {bus}")
    series = {"bus": x[:, bus], "feeder": x.sum(axis=1) / x.shape[1]}
    day_block = np.repeat(series["feeder"].reshape(-1, BLOCK_MIN).mean(axis=1) > 0.0, BLOCK_MIN)
    pair = day_block[1:] & day_block[:-1]
    out: dict = {"n_days": x.shape[0] // MINUTES_PER_DAY}
    for name, s in series.items():
        ramp = np.abs(np.diff(s))[pair]
        p50, p99 = np.percentile(ramp, [50.0, 99.0]) if ramp.size else (0.0, 0.0)
        out[f"{name}_ramp_p50_kw_per_kwp"] = float(p50)
        out[f"{name}_ramp_p99_kw_per_kwp"] = float(p99)
        out[f"{name}_ramp_max_kw_per_kwp"] = float(ramp.max()) if ramp.size else 0.0
        ex = _ten_minute_excess(s)
        out[f"{name}_excess_10min_median_day_kw_per_kwp"] = float(np.median(ex))
        out[f"{name}_excess_10min_max_kw_per_kwp"] = float(ex.max())
        at = (s >= ac_limit_kw_per_kwp - 1e-9).reshape(-1, MINUTES_PER_DAY).any(axis=1)
        out[f"{name}_days_at_ac_limit"] = int(at.sum())
    b99 = out["bus_ramp_p99_kw_per_kwp"]
    ratio = out["feeder_ramp_p99_kw_per_kwp"] / b99 if b99 > 0.0 else 1.0
    out["feeder_to_bus_ramp_p99_ratio"] = float(ratio)
    out["feeder_smoother_than_bus"] = bool(ratio < 1.0)
    return out


# ------------------------------------------------------------------------------------------------
# fit of the point-sensor noise to measured one-minute irradiance
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PvNoiseFit:
    """Result of :func:`fit_pv_noise` (all per-bin arrays have shape (n_bins,)).

    Attributes
    ----------
    kc_bin_lo, kc_bin_hi : numpy.ndarray
        Clear-sky-index range ``[lo, hi)`` of each bin [-].
    kc_knots : numpy.ndarray
        Knot of each bin: the mean clear-sky index of its blocks [-].
    n_blocks_per_bin : numpy.ndarray
        Measured blocks per bin [-].
    measured_sigma : numpy.ndarray
        Measured mean within-block spread of ``log(x / mu)`` per bin [-].
    measured_rho : numpy.ndarray
        Measured pooled autocorrelation at lags 1-3 of the block-demeaned ``log(x / mu)``, shape (3,) [-].
    sigma_log_knots : numpy.ndarray
        Fitted model spread at each knot [-].
    window_min : int
        Fitted correlation window [min].
    model_sigma : numpy.ndarray
        The same statistic as ``measured_sigma`` of the fitted model run on the measured 15-minute
        means [-].
    model_rho : numpy.ndarray
        Likewise for ``measured_rho``, shape (3,) [-].
    n_blocks : int
        Blocks used [-].
    """

    kc_bin_lo: np.ndarray
    kc_bin_hi: np.ndarray
    kc_knots: np.ndarray
    n_blocks_per_bin: np.ndarray
    measured_sigma: np.ndarray
    measured_rho: np.ndarray
    sigma_log_knots: np.ndarray
    window_min: int
    model_sigma: np.ndarray
    model_rho: np.ndarray
    n_blocks: int


def _block_log_spread(blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per block std of the demeaned ``log(x / mu)`` and the demeaned residuals, blocks (n, 15)."""
    r = np.log(blocks / blocks.mean(axis=1, keepdims=True))
    r -= r.mean(axis=1, keepdims=True)
    return r.std(axis=1), r


def _pooled_rho(r: np.ndarray) -> np.ndarray:
    den = (r * r).sum()
    return np.array([(r[:, lag:] * r[:, :-lag]).sum() / den for lag in (1, 2, 3)])


def fit_pv_noise(
    x_min: np.ndarray,
    clear_sky_min: np.ndarray,
    rng: np.random.Generator,
    kc_edges: np.ndarray,
    min_clear_sky: float,
    max_window_min: int = 15,
    n_sim: int = 16,
    n_iter: int = 8,
    block_min: int = BLOCK_MIN,
) -> PvNoiseFit:
    """Fit the point-sensor noise table ``sigma(kc)`` and window to measured one-minute data.

    Method of moments, as :func:`plant_sim.inputs.disaggregation.fit_minute_variability` but per clear-sky
    index bin. Used blocks: complete (finite), every minute positive, clear-sky block mean at least
    ``min_clear_sky``. Measured per bin: the mean within-block standard deviation of
    ``log(x / mu_b)``; pooled over all used blocks: the autocorrelation at lags 1-3 of the
    block-demeaned ``log(x / mu_b)``. The model (:func:`plant_sim.inputs.disaggregation.disaggregate` with
    ``sigma_b = interp(kc_b, knots, sigma_knots)``) is run ``n_sim`` times on the measured 15-minute
    means themselves (common random numbers) and the same statistics are taken on the same blocks:
    the window is the one whose autocorrelation is closest (least squares over lags 1-3), and the
    knots are corrected by the fixed point ``sigma_k <- sigma_k * measured_k / model_k``
    (``n_iter`` times; window chosen again after the first round, then ``n_iter`` more iterations).

    Parameters
    ----------
    x_min : numpy.ndarray
        Measured minutes, shape (n,), NaN allowed [any unit, e.g. W/m2].
    clear_sky_min : numpy.ndarray
        Clear-sky value of the same minutes, same unit, shape (n,).
    rng : numpy.random.Generator
        For the simulations.
    kc_edges : numpy.ndarray
        Increasing clear-sky-index bin edges (the last may be ``inf``), shape (n_bins + 1,) [-].
    min_clear_sky : float
        Smallest clear-sky block mean of a used block, same unit as ``x_min``.
    max_window_min : int
        Longest window tried [min].
    n_sim : int
        Model realisations per evaluation [-].
    n_iter : int
        Fixed-point iterations per round [-].
    block_min : int
        Minutes per block [-].

    Returns
    -------
    PvNoiseFit
        Bins without blocks are dropped.
    """
    x = np.asarray(x_min, dtype=np.float64)
    cs = np.asarray(clear_sky_min, dtype=np.float64)
    if x.shape != cs.shape or x.ndim != 1:
        raise ValueError(f"x_min and clear_sky_min must be 1-D of one shape, got {x.shape} and {cs.shape}")
    n = x.size // block_min * block_min
    xb = x[:n].reshape(-1, block_min)
    csb = cs[:n].reshape(-1, block_min)
    with np.errstate(invalid="ignore", divide="ignore"):
        cs_mu = np.nanmean(np.where(np.isfinite(csb), csb, np.nan), axis=1)
        finite = np.all(np.isfinite(xb), axis=1)
        mu_all = np.where(np.any(np.isfinite(xb), axis=1), np.nanmean(np.maximum(xb, 0.0), axis=1), 0.0)
        kc = np.where(cs_mu > 0.0, mu_all / cs_mu, 0.0)
    mu_all = np.nan_to_num(mu_all)
    kc = np.nan_to_num(kc)
    used = finite & np.all(np.where(finite[:, None], xb, 0.0) > 0.0, axis=1) & (cs_mu >= min_clear_sky)
    edges = np.asarray(kc_edges, dtype=np.float64)
    bin_of = np.digitize(kc, edges) - 1
    in_bins = used & (bin_of >= 0) & (bin_of < edges.size - 1)
    keep_bins = np.array([np.any(in_bins & (bin_of == k)) for k in range(edges.size - 1)])
    bins = np.flatnonzero(keep_bins)
    sel = np.flatnonzero(in_bins)
    sel_bin = np.searchsorted(bins, bin_of[sel])  # 0 .. n_kept_bins - 1
    counts = np.bincount(sel_bin, minlength=bins.size)

    meas_spread, meas_r = _block_log_spread(xb[sel])
    meas_sigma = np.bincount(sel_bin, weights=meas_spread, minlength=bins.size) / counts
    meas_rho = _pooled_rho(meas_r)
    knots = np.bincount(sel_bin, weights=kc[sel], minlength=bins.size) / counts
    seed = int(rng.integers(2**62))
    means = np.repeat(mu_all[:, None], n_sim, axis=1)

    def simulate(sig_knots: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
        sig_b = np.interp(kc, knots, sig_knots)
        sim = disaggregate(means, np.repeat(sig_b[:, None], n_sim, axis=1), w, np.random.default_rng(seed))
        sb = sim.reshape(-1, block_min, n_sim)[sel].transpose(2, 0, 1).reshape(-1, block_min)
        spread, r = _block_log_spread(sb)
        per_bin = np.bincount(np.tile(sel_bin, n_sim), weights=spread, minlength=bins.size) / (counts * n_sim)
        return per_bin, _pooled_rho(r)

    def best_window(sig_knots: np.ndarray) -> int:
        errs = [
            float(np.sum((simulate(sig_knots, w)[1] - meas_rho) ** 2)) for w in range(1, max_window_min + 1)
        ]
        return int(np.argmin(errs)) + 1

    sig = meas_sigma.copy()
    window = best_window(sig)
    for round_no in range(2):
        for _ in range(n_iter):
            model_sigma, _ = simulate(sig, window)
            sig = sig * np.where(model_sigma > 0.0, meas_sigma / np.maximum(model_sigma, 1e-300), 1.0)
        if round_no == 0:
            window = best_window(sig)
    model_sigma, model_rho = simulate(sig, window)
    return PvNoiseFit(
        kc_bin_lo=edges[bins],
        kc_bin_hi=edges[bins + 1],
        kc_knots=knots,
        n_blocks_per_bin=counts,
        measured_sigma=meas_sigma,
        measured_rho=meas_rho,
        sigma_log_knots=sig,
        window_min=window,
        model_sigma=model_sigma,
        model_rho=model_rho,
        n_blocks=int(sel.size),
    )
