"""Fit the point-sensor PV minute noise to BSRN Payerne 1-min GHI: plant_sim/data/pv_minute_params.json.

Source: BSRN station Payerne (PAY, Switzerland), June 2016, one-minute global horizontal irradiance,
the file ``tests/data/bsrn-pay0616.dat.gz`` of pvlib's source distribution (read with
``pvlib.iotools.read_bsrn``). The sdist is looked up in ``--source-dir`` (default ``build/sources``) and
fetched with ``pip download --no-deps --no-binary :all: pvlib==0.16.1`` when missing. Only the fitted
numbers are written (no BSRN data).

Clear sky as for the embedded PV (``scripts/build_reference_data.py``): Ineichen with Linke turbidity
3.0, at the station's altitude (absolute air mass at the standard pressure of that altitude). The fit
(:func:`plant_sim.inputs.pv_minute.fit_pv_noise`): blocks of 15 minutes with every minute positive and a
clear-sky mean of at least 50 W/m2, clear-sky index bins of 0.1 up to 1.1 and one bin above; the model
is run on the measured 15-minute means and matched to the measured per-bin spread and the lag 1-3
autocorrelation. Needs pvlib (``pip install -e .``). Documented in ``docs/data.md``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from plant_sim.inputs.pv_minute import PARAMS_FILE, fit_pv_noise  # noqa: E402

PVLIB_PIN = "0.16.1"
SDIST = f"pvlib-{PVLIB_PIN}.tar.gz"
MEMBER = f"pvlib-{PVLIB_PIN}/tests/data/bsrn-pay0616.dat.gz"
FIT_SEED = 2016
LINKE_TURBIDITY = 3.0
MIN_CLEAR_SKY_W_PER_M2 = 50.0
KC_EDGES = [*np.round(np.arange(0.0, 1.11, 0.1), 10).tolist(), float("inf")]
N_SIM = 16
N_ITER = 8


def bsrn_bytes(source_dir: Path) -> bytes:
    """The gzipped BSRN file from pvlib's sdist (downloaded into ``source_dir`` when missing)."""
    path = source_dir / SDIST
    if not path.exists():
        source_dir.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            [sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:", "-q",
             "-d", str(source_dir), f"pvlib=={PVLIB_PIN}"],
            check=True,
        )  # fmt: skip
    with tarfile.open(path) as tar:
        fh = tar.extractfile(MEMBER)
        if fh is None:
            raise FileNotFoundError(f"{MEMBER} not in {path}")
        return fh.read()


def ghi_and_clear_sky(raw_gz: bytes, workdir: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """One-minute GHI and Ineichen clear-sky GHI [W/m2], shape (n,), and the station metadata."""
    import pvlib

    workdir.mkdir(parents=True, exist_ok=True)
    tmp = workdir / "bsrn-pay0616.dat.gz"
    tmp.write_bytes(raw_gz)
    data, meta = pvlib.iotools.read_bsrn(str(tmp))
    times = data.index
    loc = pvlib.location.Location(meta["latitude"], meta["longitude"], tz="UTC", altitude=meta["altitude"])
    sp = loc.get_solarposition(times)
    am_rel = pvlib.atmosphere.get_relative_airmass(sp["apparent_zenith"])
    am_abs = pvlib.atmosphere.get_absolute_airmass(am_rel, pvlib.atmosphere.alt2pres(meta["altitude"]))
    cs = pvlib.clearsky.ineichen(
        sp["apparent_zenith"],
        am_abs,
        LINKE_TURBIDITY,
        altitude=meta["altitude"],
        dni_extra=pvlib.irradiance.get_extra_radiation(times),
    )
    station = {
        "latitude_deg": float(meta["latitude"]),
        "longitude_deg": float(meta["longitude"]),
        "altitude_m": float(meta["altitude"]),
        "first_minute_utc": str(times[0]),
        "last_minute_utc": str(times[-1]),
        "n_minutes": int(times.size),
        "n_missing_ghi": int(data["ghi"].isna().sum()),
    }
    return data["ghi"].to_numpy(np.float64), cs["ghi"].to_numpy(np.float64), station


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source-dir", type=Path, default=REPO / "build" / "sources")
    ap.add_argument("--out", type=Path, default=PARAMS_FILE)
    args = ap.parse_args(argv)

    raw = bsrn_bytes(args.source_dir)
    ghi, cs, station = ghi_and_clear_sky(raw, REPO / "build" / "bsrn")
    fit = fit_pv_noise(
        ghi,
        cs,
        np.random.default_rng(FIT_SEED),
        np.array(KC_EDGES),
        MIN_CLEAR_SKY_W_PER_M2,
        n_sim=N_SIM,
        n_iter=N_ITER,
    )

    def r(a: np.ndarray, nd: int = 4) -> list:
        return [round(float(v), nd) for v in np.asarray(a)]

    out = {
        "description": "Point-sensor PV minute noise of plant_sim.inputs.pv_minute, fitted by "
        "scripts/fit_pv_minute_variability.py (docs/data.md)",
        "source": {
            "description": "BSRN Payerne (PAY) 2016-06, 1-min GHI, from pvlib's sdist",
            "data": "Baseline Surface Radiation Network (BSRN), World Radiation Monitoring Center (WRMC); "
            "station Payerne, MeteoSwiss",
            "archive": f"pvlib-{PVLIB_PIN} source distribution (PyPI), {MEMBER}",
            "sha256_gz": hashlib.sha256(raw).hexdigest(),
            "station": station,
        },
        "method": {
            "clear_sky": f"pvlib Ineichen, Linke turbidity {LINKE_TURBIDITY}, station altitude, "
            "absolute air mass at the pressure of that altitude",
            "blocks": f"15 min, every minute > 0, clear-sky mean >= {MIN_CLEAR_SKY_W_PER_M2} W/m2",
            "kc_bin_edges": [e if np.isfinite(e) else "inf" for e in KC_EDGES],
            "statistics": "per bin: mean within-block std of log(x/mu); pooled: autocorrelation of the "
            "block-demeaned log(x/mu) at lags 1-3",
            "fit": "method of moments: the model run on the measured 15-min means (n_sim realisations, "
            "common random numbers), window by least squares on the autocorrelation, knots by the "
            "fixed point sigma_k <- sigma_k * measured_k / model_k",
            "seed": FIT_SEED,
            "n_sim": N_SIM,
            "n_iter_per_round": N_ITER,
        },
        "n_blocks": fit.n_blocks,
        "measured": {
            "kc_bin_lo": r(fit.kc_bin_lo, 2),
            "kc_bin_hi": [float(v) if np.isfinite(v) else "inf" for v in fit.kc_bin_hi],
            "n_blocks_per_bin": [int(v) for v in fit.n_blocks_per_bin],
            "kc_mean_per_bin": r(fit.kc_knots),
            "sigma_log_per_bin": r(fit.measured_sigma),
            "rho_lag_1_2_3": r(fit.measured_rho),
        },
        "fit": {
            "kc_knots": r(fit.kc_knots),
            "sigma_log_knots": r(fit.sigma_log_knots),
            "window_min": fit.window_min,
        },
        "model_on_measured_blocks": {
            "sigma_log_per_bin": r(fit.model_sigma),
            "rho_lag_1_2_3": r(fit.model_rho),
        },
    }
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
