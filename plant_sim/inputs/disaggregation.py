"""15-minute to 1-minute disaggregation that keeps every 15-minute mean exactly (pure numpy).

Model, per series and per 15-minute block ``b`` with mean ``mu_b``:

1. a smooth base curve ``base``: the piecewise-linear curve through the block means placed at the
   block centres (minute 7 of each block), rescaled block by block so that its block mean is ``mu_b``;
2. a multiplicative, log-normal fluctuation ``w = exp(sigma_b * z - sigma_b**2 / 2)`` (seeded);
3. the minute values ``x = base * w``, rescaled block by block so that their mean is exactly ``mu_b``.

The result is non-negative wherever the means are, zero in blocks whose mean is zero (PV at night),
and ``x.reshape(-1, 15).mean(axis=1) == mu`` to rounding. ``sigma_b`` is the within-block spread of
``log(x / mu_b)`` and ``z`` a unit-variance moving average of white noise over ``window_min`` minutes
(:func:`smoothed_normal`); for household load both are fitted constants (see :func:`fit_minute_variability`
and ``docs/data.md``), for PV it depends on the clear-sky index (:func:`pv_sigma_log`).
"""

from __future__ import annotations

import numpy as np

BLOCK_MIN = 15


def smoothed_normal(rng: np.random.Generator, n: int, k: int, window_min: int) -> np.ndarray:
    """Unit-variance moving average of white noise along axis 0.

    A boxcar of ``window_min`` samples gives the triangular autocorrelation
    ``rho(lag) = max(0, 1 - lag / window_min)``: fluctuations that live a few minutes (appliance cycles,
    passing clouds) and are independent beyond the window.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.
    n, k : int
        Number of samples [-] and of independent series [-].
    window_min : int
        Boxcar length, ``>= 1`` [min].

    Returns
    -------
    numpy.ndarray
        Shape (n, k), float64.
    """
    w = int(window_min)
    if w < 1:
        raise ValueError("window_min must be >= 1")
    e = rng.standard_normal((n + w - 1, k))
    if w == 1:
        return e
    c = np.cumsum(e, axis=0)
    out = c[w - 1 :].copy()
    out[1:] -= c[: n - 1]
    return out / np.sqrt(w)


def mean_preserving_base(means: np.ndarray, block_min: int = BLOCK_MIN) -> np.ndarray:
    """Smooth minute curve with exactly the given block means.

    Parameters
    ----------
    means : numpy.ndarray
        Block means, shape (n_blocks,) or (n_blocks, k), non-negative.
    block_min : int
        Samples per block [-].

    Returns
    -------
    numpy.ndarray
        Shape (n_blocks * block_min,) or (n_blocks * block_min, k).
    """
    m = np.asarray(means, dtype=np.float64)
    one_d = m.ndim == 1
    m2 = m[:, None] if one_d else m
    nb, k = m2.shape
    # minute j of block b lies (j - centre) / block_min block widths from the block centre: linear
    # between this block's mean and the previous (j < centre) or next (j > centre) one; the end
    # blocks extrapolate flat.
    d = (np.arange(block_min) - block_min // 2) / block_min
    w_prev = np.maximum(-d, 0.0)
    w_next = np.maximum(d, 0.0)
    w_self = 1.0 - w_prev - w_next
    prev = np.concatenate((m2[:1], m2[:-1]))
    nxt = np.concatenate((m2[1:], m2[-1:]))
    base = (
        prev[:, None, :] * w_prev[None, :, None]
        + m2[:, None, :] * w_self[None, :, None]
        + nxt[:, None, :] * w_next[None, :, None]
    ).reshape(nb * block_min, k)
    base = _rescale_blocks(base, m2, block_min)
    return base[:, 0] if one_d else base


def _rescale_blocks(x: np.ndarray, means: np.ndarray, block_min: int) -> np.ndarray:
    """Multiply each block of ``x`` (n_blocks*block_min, k) so that its mean equals ``means``."""
    nb, k = means.shape
    xb = x.reshape(nb, block_min, k)
    cur = xb.mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(cur > 0.0, means / cur, 0.0)
    xb = xb * f[:, None, :]
    # blocks whose current mean is zero but whose target is not: flat at the target
    flat = ((cur <= 0.0) & (means > 0.0))[:, None, :]
    xb = np.where(flat, means[:, None, :], xb)
    return xb.reshape(nb * block_min, k)


def disaggregate(
    means: np.ndarray,
    sigma_log: float | np.ndarray,
    window_min: int,
    rng: np.random.Generator,
    block_min: int = BLOCK_MIN,
) -> np.ndarray:
    """Disaggregate block means to minutes, keeping every block mean exactly.

    Parameters
    ----------
    means : numpy.ndarray
        Block means, shape (n_blocks,) or (n_blocks, k), non-negative, no NaN [any power unit].
    sigma_log : float or numpy.ndarray
        Log-normal spread of the minute fluctuation, scalar or broadcastable to ``means`` [-].
    window_min : int
        Correlation length of the fluctuation (boxcar of :func:`smoothed_normal`) [min].
    rng : numpy.random.Generator
        Source of randomness (seeded by the caller).
    block_min : int
        Minutes per block [-].

    Returns
    -------
    numpy.ndarray
        Minute values, shape (n_blocks * block_min,) or (n_blocks * block_min, k), same unit as ``means``.
    """
    m = np.asarray(means, dtype=np.float64)
    one_d = m.ndim == 1
    m2 = m[:, None] if one_d else m
    nb, k = m2.shape
    base = mean_preserving_base(m2, block_min)
    sig = None
    if np.ndim(sigma_log):
        sa = np.asarray(sigma_log, dtype=np.float64)
        sig = np.broadcast_to(sa[:, None] if one_d else sa, m2.shape)
    z = smoothed_normal(rng, nb * block_min, k, window_min)
    if sig is None:
        s = float(sigma_log)
        w = np.exp(s * z - 0.5 * s * s)
    else:
        s_min = np.repeat(sig, block_min, axis=0)
        w = np.exp(s_min * z - 0.5 * s_min * s_min)
    x = _rescale_blocks(base * w, m2, block_min)
    return x[:, 0] if one_d else x


def pv_sigma_log(clear_sky_index: np.ndarray, sigma_max: float) -> np.ndarray:
    """Minute variability of PV versus the 15-minute clear-sky index.

    ``sigma = sigma_max * 4 * kc * (1 - kc)`` for ``0 < kc < 1``, zero otherwise: none under a clear sky
    (``kc >= 1``) or a closed overcast (``kc -> 0``) and at night, most at broken clouds (``kc = 0.5``).

    Parameters
    ----------
    clear_sky_index : numpy.ndarray
        15-minute PV power divided by the clear-sky PV power, NaN at night [-].
    sigma_max : float
        Spread at ``kc = 0.5`` [-].

    Returns
    -------
    numpy.ndarray
        Same shape as ``clear_sky_index`` [-].
    """
    kc = np.nan_to_num(np.asarray(clear_sky_index, dtype=np.float64), nan=0.0)
    kc = np.clip(kc, 0.0, 1.0)
    return sigma_max * 4.0 * kc * (1.0 - kc)


def block_stats(x_min: np.ndarray, block_min: int = BLOCK_MIN) -> tuple[float, np.ndarray]:
    """Within-block spread and autocorrelation (lags 1 to 3) of ``log(x / block mean)``.

    Parameters
    ----------
    x_min : numpy.ndarray
        Minute values, shape (n_blocks * block_min,) or (n_blocks * block_min, k), strictly positive
        blocks only are used.
    block_min : int
        Minutes per block [-].

    Returns
    -------
    sigma_log : float
        Mean over blocks of the standard deviation of ``log(x / mu_b)`` [-].
    rho : numpy.ndarray
        Pooled autocorrelation at lags 1, 2, 3 of the block-demeaned ``log(x / mu_b)``, shape (3,) [-].
    """
    x = np.asarray(x_min, dtype=np.float64)
    x2 = x[:, None] if x.ndim == 1 else x
    b = x2.reshape(-1, block_min, x2.shape[1]).transpose(0, 2, 1).reshape(-1, block_min)
    b = b[np.all(b > 0.0, axis=1) & np.all(np.isfinite(b), axis=1)]
    r = np.log(b / b.mean(axis=1, keepdims=True))
    r = r - r.mean(axis=1, keepdims=True)
    sigma = float(np.mean(r.std(axis=1)))
    den = (r * r).sum()
    rho = np.array([(r[:, lag:] * r[:, :-lag]).sum() / den for lag in (1, 2, 3)])
    return sigma, rho


def fit_minute_variability(
    x_min: np.ndarray, rng: np.random.Generator, block_min: int = BLOCK_MIN, max_window_min: int = 15
) -> tuple[float, int, float, np.ndarray]:
    """Fit ``(sigma_log, window_min)`` of :func:`disaggregate` to measured minute data (method of moments).

    The measured within-block spread and autocorrelation at lags 1-3 of ``log(x / mu_b)``
    (:func:`block_stats`) are matched by running the model on the measured 15-minute means themselves,
    for every window length (the smooth base and the block demeaning shift both statistics, so they are
    not the model parameters themselves).

    Parameters
    ----------
    x_min : numpy.ndarray
        Measured minute values, shape (n,), NaN allowed (blocks with NaN are skipped) [kW].
    rng : numpy.random.Generator
        For the simulation.
    block_min : int
        Minutes per block [-].
    max_window_min : int
        Longest window tried [min].

    Returns
    -------
    sigma_log : float
        Model spread [-].
    window_min : int
        Model correlation window [min].
    measured_sigma : float
        Measured within-block spread [-].
    measured_rho : numpy.ndarray
        Measured autocorrelation at lags 1-3, shape (3,) [-].
    """
    x = np.asarray(x_min, dtype=np.float64)
    n = x.size // block_min * block_min
    blocks = x[:n].reshape(-1, block_min)
    complete = np.all(np.isfinite(blocks), axis=1) & np.all(blocks > 0.0, axis=1)
    meas_sigma, meas_rho = block_stats(blocks[complete].ravel(), block_min)
    mu = np.where(complete, np.nan_to_num(blocks.mean(axis=1)), 0.0)

    def simulate(sigma: float, w: int) -> tuple[float, np.ndarray]:
        sim = disaggregate(mu, sigma, w, rng, block_min).reshape(-1, block_min)
        return block_stats(sim[complete].ravel(), block_min)

    best = (np.inf, 1)
    for w in range(1, max_window_min + 1):
        _, r = simulate(meas_sigma, w)
        err = float(np.sum((r - meas_rho) ** 2))
        if err < best[0]:
            best = (err, w)
    window = best[1]
    sigma = meas_sigma
    for _ in range(3):  # fixed-point correction of the spread
        s_sim, _ = simulate(sigma, window)
        sigma *= meas_sigma / s_sim
    return float(sigma), window, meas_sigma, meas_rho


def disaggregate_group_sums(
    means: np.ndarray,
    group: np.ndarray,
    sigma_log: float,
    window_min: int,
    rng: np.random.Generator,
    block_min: int = BLOCK_MIN,
) -> np.ndarray:
    """Minute series of group sums (e.g. the households of a bus), keeping every group's block means.

    Equivalent in mean, variance and autocorrelation to summing :func:`disaggregate` over the members
    of each group (independent members), but generates one fluctuation series per group instead of one
    per member: the group's minute value is its smooth base (sum of the members' block means,
    :func:`mean_preserving_base`) plus a Gaussian fluctuation of standard deviation
    ``sqrt(exp(sigma_log**2) - 1) * sqrt(sum_members base_m**2)``, where the members' bases are taken
    in the block's proportions (``base_group * rms(mu_m) / sum(mu_m)``). The result is clipped at zero and
    rescaled block by block, so the group's block means are kept exactly.

    Parameters
    ----------
    means : numpy.ndarray
        Members' block means, shape (n_blocks, n_members), non-negative, no NaN [kW].
    group : numpy.ndarray
        Group index of each member, integers ``0 .. n_groups - 1``, shape (n_members,).
    sigma_log : float
        Log-normal spread of one member's minute fluctuation [-].
    window_min : int
        Correlation length of the fluctuation [min].
    rng : numpy.random.Generator
        Source of randomness.
    block_min : int
        Minutes per block [-].

    Returns
    -------
    numpy.ndarray
        Shape (n_blocks * block_min, n_groups) [kW].
    """
    m = np.asarray(means, dtype=np.float64)
    g = np.asarray(group, dtype=np.int64)
    n_groups = int(g.max()) + 1
    onehot = np.zeros((m.shape[1], n_groups))
    onehot[np.arange(m.shape[1]), g] = 1.0
    sum_mu = m @ onehot
    rms_mu = np.sqrt((m * m) @ onehot)
    base = mean_preserving_base(sum_mu, block_min)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(sum_mu > 0.0, rms_mu / sum_mu, 0.0)
    spread = base * np.repeat(np.sqrt(np.expm1(sigma_log * sigma_log)) * ratio, block_min, axis=0)
    z = smoothed_normal(rng, base.shape[0], n_groups, window_min)
    x = np.maximum(base + spread * z, 0.0)
    return _rescale_blocks(x, sum_mu, block_min)


def cap_keeping_means(x_min: np.ndarray, cap: float, block_min: int = BLOCK_MIN) -> np.ndarray:
    """Limit minute values to ``cap`` and give the clipped energy to the other minutes of the block.

    The excess of each block is spread over its minutes in proportion to their headroom
    ``cap - x``, so block means are kept exactly and no minute exceeds ``cap`` as long as every block
    mean is at most ``cap`` (blocks whose mean exceeds ``cap`` become flat at their mean).

    Parameters
    ----------
    x_min : numpy.ndarray
        Minute values, shape (n_blocks * block_min,) [kW/kWp].
    cap : float
        Upper limit, e.g. the inverter's AC rating per kWp [kW/kWp].
    block_min : int
        Minutes per block [-].

    Returns
    -------
    numpy.ndarray
        Same shape as ``x_min``.
    """
    x = np.asarray(x_min, dtype=np.float64).reshape(-1, block_min)
    mu = x.mean(axis=1, keepdims=True)
    y = np.minimum(x, cap)
    excess = (x - y).sum(axis=1, keepdims=True)
    room = cap - y
    room_sum = room.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        y = np.where(excess > 0.0, y + excess * room / room_sum, y)
    y = np.where(mu > cap, mu, y)
    return y.reshape(np.shape(x_min))
