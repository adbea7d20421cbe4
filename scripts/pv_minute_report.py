"""Validate the PV minute models on the embedded year and draw ``docs/pv_minute_models.png``.

For the kept days of the embedded 2015 year (the calibrated 15-minute PV and clear-sky PV, as
``plant_sim.inputs.reference_data`` builds them), the reference feeder's rooftop positions
(:func:`plant_sim.grid.feeder_geometry.rooftop_positions_m`) and the daily cloud speed
(:func:`plant_sim.inputs.pv_minute.read_cloud_speed`), every model of :mod:`plant_sim.inputs.pv_minute` is
run with the PV generator of ``load_reference_year(seed)`` (``SeedSequence([seed, 20150101]).spawn(2)[1]``)
and measured: energy preservation, minute ramps and 10-minute excess of one bus and of the feeder mean
(:func:`plant_sim.inputs.pv_minute.minute_stats`), days at the AC limit, run time. Also, per WVM timescale,
the variance of the ``wvm`` feeder-mean and single-bus fluctuations relative to a point sensor.

The day drawn: among the days whose PV energy is above the median, the one where the point-sensor
model's largest minute above its 10-minute mean is largest.

    .venv/bin/python scripts/pv_minute_report.py [--seed 0] [--png docs/pv_minute_models.png] [--json F]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from _machine import cpu_model  # noqa: E402

from plant_sim.grid.feeder_geometry import rooftop_positions_m  # noqa: E402
from plant_sim.grid.feeder_io import load_reference_feeder  # noqa: E402
from plant_sim.inputs import pv_minute as pm  # noqa: E402
from plant_sim.inputs import reference_data as rd  # noqa: E402
from plant_sim.inputs.disaggregation import mean_preserving_base  # noqa: E402
from plant_sim.plots.pv_minute import plot_pv_minute_models  # noqa: E402
from plant_sim.timebase import MINUTES_PER_DAY, MINUTES_PER_HOUR  # noqa: E402


def reference_inputs(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kept days' calibrated 15-min PV and clear-sky PV [kW/kWp], and their ``day_start``.

    The 15-minute PV is taken from the loaded year's minutes (every model keeps the 15-minute means, so
    they are the calibrated means), the clear sky from the data file with the same calibration factor.
    """
    year = rd.load_reference_year(seed)
    arrays, meta = rd._read_npz(rd.DATA_DIR / rd.REFERENCE_FILE)
    all_days = np.datetime64(meta["first_day"], "D") + np.arange(int(meta["n_days"]))
    keep = np.repeat(np.isin(all_days, year.dates), 96)
    pv15 = np.asarray(year.pv_p_kw_per_kwp, dtype=np.float64)
    pv15 = pv15.reshape(-1, 15).mean(axis=1) if pv15.ndim == 1 else pv15[:, 0].reshape(-1, 15).mean(axis=1)
    raw = arrays["pv_p_kw_per_kwp_15min"].astype(np.float64)[keep]
    factor = pv15.sum() / raw.sum()
    cs15 = arrays["pv_clear_sky_kw_per_kwp_15min"].astype(np.float64)[keep] * factor
    return pv15, cs15, np.asarray(year.day_start)


def pv_rng(seed: int) -> np.random.Generator:
    """The PV generator of ``load_reference_year(seed)``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), 20150101]).spawn(2)[1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--png", type=Path, default=REPO / "docs" / "pv_minute_models.png")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per model (the best is reported)")
    args = ap.parse_args(argv)

    pv15, cs15, day_start = reference_inputs(args.seed)
    sites = rooftop_positions_m(load_reference_feeder())
    v = pm.read_cloud_speed(day_start)
    params = pm.PvMinuteParams.default()
    e_day = pv15.reshape(-1, 96).sum(axis=1) / 4.0
    results: dict = {
        "seed": args.seed,
        "n_days": int(day_start.size),
        "n_bus": len(sites),
        "cpu": cpu_model(),
        "cloud_speed_m_per_s": {
            "mean": float(v.mean()),
            "p10_p50_p90": [float(p) for p in np.percentile(v, [10, 50, 90])],
        },
        "models": {},
    }
    out: dict[str, np.ndarray] = {}
    for model in pm.PV_MINUTE_MODELS:
        times = []
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            x = pm.pv_minutes(model, pv15, cs15, sites, v, params, pv_rng(args.seed))
            times.append(time.perf_counter() - t0)
        out[model] = x
        e = x.reshape(-1, MINUTES_PER_DAY, x.shape[1]).sum(axis=1) / MINUTES_PER_HOUR
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.abs(e / e_day[:, None] - 1.0)
        m15 = x.reshape(-1, 15, x.shape[1]).mean(axis=1)
        results["models"][model] = {
            "seconds_best": round(min(times), 3),
            "seconds_all": [round(t, 3) for t in times],
            "daily_energy_max_rel_error": float(np.nanmax(rel[e_day > 0])),
            "block_mean_max_abs_error_kw_per_kwp": float(np.abs(m15 - pv15[:, None]).max()),
            "min_kw_per_kwp": float(x.min()),
            "max_kw_per_kwp": float(x.max()),
            **pm.minute_stats(x, bus=0, ac_limit_kw_per_kwp=params.ac_limit_kw_per_kwp),
        }

    # per WVM timescale: variance of the fluctuation around the base, relative to the point sensor
    base = mean_preserving_base(pv15)
    day_min = np.repeat(pv15 > 0.0, 15)

    def mode_var(f: np.ndarray) -> np.ndarray:
        return (pm.wavelet_modes(f)[0][:, day_min] ** 2).mean(axis=1)

    point = mode_var(out["point_sensor"][:, 0] - base)
    results["wvm_variance_ratio_per_timescale"] = {
        "timescales_min": (pm.wvm_timescales_s() / 60.0).tolist(),
        "bus_over_point": (mode_var(out["wvm"][:, 0] - base) / point).round(4).tolist(),
        "feeder_over_point": (mode_var(out["wvm"].mean(axis=1) - base) / point).round(4).tolist(),
    }

    excess = pm._ten_minute_excess(out["point_sensor"][:, 0])
    bright = e_day > np.median(e_day)
    day_index = int(np.flatnonzero(bright)[np.argmax(excess[bright])])
    date = str(day_start[day_index].astype("datetime64[D]"))
    results["figure_day"] = {
        "date": date,
        "rule": "largest point-sensor 10-minute excess (bus 1) among days with PV energy above the median",
        "daily_kwh_per_kwp": float(e_day[day_index]),
        "cloud_speed_m_per_s": float(v[day_index]),
    }
    if args.png:
        plot_pv_minute_models(
            out,
            day_index,
            bus=0,
            path=args.png,
            title=f"PV minute models, {date} (seed {args.seed}, cloud speed {v[day_index]:.1f} m/s)",
            pv15_kw_per_kwp=pv15,
        )
    text = json.dumps(results, indent=2)
    if args.json:
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
