"""The plant simulator: reference data, feeder, AC power flow, EWH physics, forecasts, the closed loop and
the studies on top of it (docs/architecture.md)."""

from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent / "data"
"""The package's embedded data: the reference year, PV minute parameters, cloud speeds, feeders."""
