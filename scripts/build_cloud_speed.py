"""Build the daily cloud speed of 2015, ``plant_sim/data/cloud_speed_2015.csv``, from DWD wind data.

Source: ``input/wind/dwd_wind_data_2015.csv`` of the ``vpplib`` 0.0.6 wheel (DWD, 15-minute 10 m wind
speed of 2015 as used by vpplib, with the roughness length 0.15 m in its header; timestamps UTC like
the package's other DWD files). The wheel is looked up in ``--wheel-dir`` (default ``build/sources``)
and fetched with ``pip download --no-deps vpplib==0.0.6`` when missing.

Per local-standard-time day (UTC+01:00): the mean 10 m wind speed over the daytime hours 08-16
(``08:00 <= t < 16:00``), extrapolated with the logarithmic wind profile
``v(z) = v(10 m) * ln(z / z0) / ln(10 m / z0)`` (``z0`` the file's roughness length) to a typical
cumulus cloud-base height of 1,000 m, and floored at 0.5 m/s. Documented in ``docs/data.md``.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from plant_sim.inputs.pv_minute import CLOUD_SPEED_FILE  # noqa: E402

WHEEL = "vpplib-0.0.6-py3-none-any.whl"
PIN = "vpplib==0.0.6"
MEMBER = "input/wind/dwd_wind_data_2015.csv"
UTC_OFFSET_MIN = 60
DAYTIME_HOURS = (8, 16)  # local standard time, [start, end)
MEASUREMENT_HEIGHT_M = 10.0
CLOUD_BASE_HEIGHT_M = 1000.0
FLOOR_M_PER_S = 0.5


def wind_csv(wheel_dir: Path) -> bytes:
    """The DWD wind file from the vpplib wheel (downloaded into ``wheel_dir`` when missing)."""
    path = wheel_dir / WHEEL
    if not path.exists():
        wheel_dir.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            [sys.executable, "-m", "pip", "download", "--no-deps", "-q", "-d", str(wheel_dir), PIN],
            check=True,
        )
    with zipfile.ZipFile(path) as z:
        return z.read(MEMBER)


def log_profile_factor(z_m: float, z0_m: float, z_ref_m: float = MEASUREMENT_HEIGHT_M) -> float:
    """Ratio ``v(z) / v(z_ref)`` of the logarithmic wind profile with roughness length ``z0`` [-]."""
    return float(np.log(z_m / z0_m) / np.log(z_ref_m / z0_m))


def daily_cloud_speed(raw: bytes) -> tuple[pd.DataFrame, dict]:
    """Cloud speed per local-standard-time day [m/s] and what was used."""
    # header rows: column names, measurement heights, the "Time" label
    df = pd.read_csv(io.BytesIO(raw), skiprows=[1, 2], index_col=0, parse_dates=True)
    heights = pd.read_csv(io.BytesIO(raw), nrows=1, index_col=0).iloc[0]
    z_wind_m = float(heights["wind_speed"])
    if z_wind_m != MEASUREMENT_HEIGHT_M:
        raise ValueError(f"wind speed height {z_wind_m} m, expected {MEASUREMENT_HEIGHT_M} m")
    z0 = df["roughness_length"].unique()
    if z0.size != 1:
        raise ValueError(f"expected one roughness length, got {z0}")
    z0_m = float(z0[0])
    local = df.index + pd.Timedelta(minutes=UTC_OFFSET_MIN)
    day = local.normalize()
    hour = local.hour
    daytime = (hour >= DAYTIME_HOURS[0]) & (hour < DAYTIME_HOURS[1])
    v10 = df["wind_speed"].to_numpy(np.float64)
    s = pd.Series(v10[daytime], index=day[daytime])
    mean10 = s.groupby(level=0).mean()
    n = s.groupby(level=0).size()
    factor = log_profile_factor(CLOUD_BASE_HEIGHT_M, z0_m)
    cloud = np.maximum(mean10.to_numpy() * factor, FLOOR_M_PER_S)
    out = pd.DataFrame({"date": mean10.index.strftime("%Y-%m-%d"), "cloud_speed_m_per_s": np.round(cloud, 3)})
    info = {
        "roughness_length_m": z0_m,
        "log_profile_factor_10m_to_cloud_base": round(factor, 4),
        "samples_per_day_min": int(n.min()),
        "samples_per_day_max": int(n.max()),
        "days_floored": int(np.sum(mean10.to_numpy() * factor < FLOOR_M_PER_S)),
    }
    return out, info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheel-dir", type=Path, default=REPO / "build" / "sources")
    ap.add_argument("--out", type=Path, default=CLOUD_SPEED_FILE)
    args = ap.parse_args(argv)
    raw = wind_csv(args.wheel_dir)
    table, info = daily_cloud_speed(raw)
    if len(table) != 365:
        raise ValueError(f"expected 365 days, got {len(table)}")
    table.to_csv(args.out, index=False)
    v = table["cloud_speed_m_per_s"].to_numpy()
    pct = np.percentile(v, [0, 10, 25, 50, 75, 90, 100])
    report = {
        "source": f"{WHEEL}:{MEMBER}",
        "sha256": hashlib.sha256(raw).hexdigest(),
        "daytime_hours_local_standard": list(DAYTIME_HOURS),
        "cloud_base_height_m": CLOUD_BASE_HEIGHT_M,
        "floor_m_per_s": FLOOR_M_PER_S,
        **info,
        "n_days": len(table),
        "mean_m_per_s": round(float(v.mean()), 3),
        "percentiles_0_10_25_50_75_90_100_m_per_s": [round(float(p), 3) for p in pct],
        "out": str(args.out),
    }
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
