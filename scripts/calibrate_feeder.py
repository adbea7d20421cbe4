"""Calibrate the reference 20-bus 400 V double feeder; writes plant_sim/data/feeders/reference.json.

Method (docs/feeder.md): the topology, cable types and relative lengths below are fixed; ONE common length
factor ``s`` multiplies every line's length (and with it r, x, c). ``s`` is the root of

    max_node(V_node - V_busbar) - 0.03 = 0

with zero load and 8.65 kWp per load bus at rated power, cos phi = 1, found with Brent's method on the
AC power flow (power-grid-model, Newton-Raphson, 1e-12 p.u.). The
calibrated feeder is then checked at the yearly peak (220 kW passive load, cos phi 0.97), spread uniformly
(11 kW per bus) and unevenly, for min voltage >= 0.96 p.u.

Usage::

    .venv/bin/python scripts/calibrate_feeder.py            # writes the JSON and prints the figures
    .venv/bin/python scripts/calibrate_feeder.py --check    # only checks that the committed file matches
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from plant_sim.grid.feeder import Feeder
from plant_sim.grid.feeder_io import feeder_from_dict, feeder_to_dict
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.studies.dachcz import max_rise_at

OUT = Path(__file__).resolve().parents[1] / "plant_sim" / "data" / "feeders" / "reference.json"

KWP_PER_BUS = 8.65
RISE_LIMIT_PU = 0.03
PEAK_KW = 220.0
PEAK_COS_PHI = 0.97
V_MIN_LIMIT_PU = 0.96
HOUSEHOLDS_PER_BUS = 10

# Base topology, before scaling: (line id, from bus, to bus, cable type, base length [km]).
# Feeder 1 (buses 1-10): trunk 0-1-2-3-4-5-6-7 along the street, side streets 2-8, 4-9-10.
# Feeder 2 (buses 11-20): trunk 0-11-12-13-14-15-16, side streets 12-17-18, 13-19, 15-20.
# The first section from the substation is the thickest cable, the trunk 4x150, its ends and
# the side streets 4x95, the last house groups of side streets 4x50.
BASE_LINES: list[tuple[int, int, int, str, float]] = [
    (1, 0, 1, "NAYY 4x150 SE", 0.150),
    (2, 1, 2, "NAYY 4x150 SE", 0.045),
    (3, 2, 3, "NAYY 4x95 SE", 0.040),
    (4, 3, 4, "NAYY 4x95 SE", 0.050),
    (5, 4, 5, "NAYY 4x95 SE", 0.045),
    (6, 5, 6, "NAYY 4x50 SE", 0.040),
    (7, 6, 7, "NAYY 4x50 SE", 0.035),
    (8, 2, 8, "NAYY 4x50 SE", 0.040),
    (9, 4, 9, "NAYY 4x95 SE", 0.045),
    (10, 9, 10, "NAYY 4x50 SE", 0.035),
    (11, 0, 11, "NAYY 4x150 SE", 0.120),
    (12, 11, 12, "NAYY 4x150 SE", 0.050),
    (13, 12, 13, "NAYY 4x95 SE", 0.045),
    (14, 13, 14, "NAYY 4x95 SE", 0.040),
    (15, 14, 15, "NAYY 4x95 SE", 0.045),
    (16, 15, 16, "NAYY 4x50 SE", 0.040),
    (17, 12, 17, "NAYY 4x95 SE", 0.050),
    (18, 17, 18, "NAYY 4x50 SE", 0.030),
    (19, 13, 19, "NAYY 4x50 SE", 0.035),
    (20, 15, 20, "NAYY 4x50 SE", 0.040),
]


def base_feeder_dict() -> dict:
    """The uncalibrated reference feeder as a feeder-file dict."""
    buses = [{"id": 0, "name": "busbar", "households": 0, "has_ewh": False, "pv_share": 0.0}]
    for b in range(1, 21):
        buses.append(
            {"id": b, "name": f"N{b}", "households": HOUSEHOLDS_PER_BUS, "has_ewh": True, "pv_share": 1 / 20}
        )
    lines = [
        {"id": i, "from_bus": f, "to_bus": t, "cable_type": c, "length_km": length}
        for i, f, t, c, length in BASE_LINES
    ]
    return {
        "format": "pvdr-feeder",
        "version": 1,
        "name": "reference: 20-bus 400 V suburban double feeder",
        "u_rated_v": 400.0,
        "f_hz": 50.0,
        "slack": {"bus": 0, "v_pu": 1.01},
        "buses": buses,
        "lines": lines,
    }


def peak_cases(n_bus: int) -> dict[str, np.ndarray]:
    """Peak-load splits of 220 kW over the load buses [kW], each shape (n_bus,)."""
    rng = np.random.default_rng(20260101)
    uniform = np.full(n_bus, PEAK_KW / n_bus)
    random = rng.uniform(0.7, 1.3, n_bus)
    ramp = np.linspace(0.8, 1.2, n_bus // 2)
    far_heavy = np.r_[ramp, ramp]  # heavier loads towards the feeder ends (bus numbers grow outwards)
    feeder_split = np.r_[np.full(n_bus // 2, 1.1), np.full(n_bus - n_bus // 2, 0.9)]
    cases = {"uniform": uniform}
    for name, w in (
        ("random +-30 %", random),
        ("far end heavier", far_heavy),
        ("55/45 feeder split", feeder_split),
    ):
        cases[name] = PEAK_KW * w / w.sum()
    return cases


def evaluate(feeder: Feeder) -> dict:
    """DACHCZ rise at 8.65 kWp/bus and min voltages at the 220 kW peak for each split."""
    engine = PowerFlowEngine(feeder, method="newton_raphson", tolerance_pu=1e-12)
    rise = float(max_rise_at(feeder, KWP_PER_BUS * feeder.n_load_bus, engine=engine)[0])
    tan_phi = np.tan(np.arccos(PEAK_COS_PHI))
    out: dict = {"dachcz_rise_pu": rise, "peak": {}}
    for name, p_kw in peak_cases(feeder.n_load_bus).items():
        res = engine.run(p_kw, p_kw * tan_phi, line_loading=True)
        out["peak"][name] = {
            "v_min_pu": float(res.v_min_pu[0]),
            "p_slack_kw": float(res.p_slack_kw[0]),
            "line_loading_max": float(res.line_loading_max.max()),
        }
    return out


def calibrate() -> tuple[Feeder, float, dict]:
    """Find the common length factor and return (calibrated feeder, factor, evaluation)."""
    base = feeder_from_dict(base_feeder_dict(), source="base")

    def excess(scale: float) -> float:
        scaled = base.with_length_scale(scale)
        return float(max_rise_at(scaled, KWP_PER_BUS * base.n_load_bus)[0]) - RISE_LIMIT_PU

    scale = float(brentq(excess, 0.1, 10.0, xtol=1e-12, rtol=1e-14))
    calibrated = base.with_length_scale(scale)
    return calibrated, scale, evaluate(calibrated)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check the committed file")
    args = parser.parse_args(argv)
    feeder, scale, figures = calibrate()
    data = feeder_to_dict(feeder)
    data["meta"] = {
        "calibration": {
            "script": "scripts/calibrate_feeder.py",
            "length_scale": scale,
            "target": f"DACHCZ rise {RISE_LIMIT_PU} p.u. at {KWP_PER_BUS} kWp per bus, zero load, cos phi 1",
            "dachcz_rise_pu": figures["dachcz_rise_pu"],
            "peak_kw": PEAK_KW,
            "peak_cos_phi": PEAK_COS_PHI,
            "peak_v_min_pu": {k: v["v_min_pu"] for k, v in figures["peak"].items()},
            "base_lengths_km": {str(i): length for i, _, _, _, length in BASE_LINES},
        }
    }
    text = json.dumps(data, indent=2) + "\n"
    sys.stdout.write(json.dumps({"length_scale": scale, **figures}, indent=2) + "\n")
    if args.check:
        committed = json.loads(OUT.read_text(encoding="utf-8"))
        same = abs(committed["meta"]["calibration"]["length_scale"] - scale) < 1e-9
        sys.stdout.write("committed file matches\n" if same else "committed file is OUT OF DATE\n")
        return 0 if same else 1
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text, encoding="utf-8")
    ok = all(v["v_min_pu"] >= V_MIN_LIMIT_PU for v in figures["peak"].values())
    return 0 if ok else 2


if __name__ == "__main__":
    raise SystemExit(main())
