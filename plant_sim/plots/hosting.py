"""Figures of ``pvdr hosting-capacity``: the rise by bus and penetration, the nodal hosting capacity."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _pyplot():
    """matplotlib's pyplot on the file-only backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    fig.clf()
    _pyplot().close(fig)
    return path


def plot_rise_by_bus(results: dict[str, Any], path: Path) -> Path:
    """Heat map of each bus's rise over the busbar [% of nominal] against penetration [%], 3 % contour."""
    plt = _pyplot()
    rb = results["rise_by_bus"]
    pens = np.asarray(rb["penetration_pct"], dtype=float)
    rise = 100.0 * np.asarray(rb["rise_pu"], dtype=float)  # (P, B)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    mesh = ax.pcolormesh(np.arange(rise.shape[1]), pens, rise, shading="nearest", cmap="viridis")
    if rise.max() > 3.0 > rise.min():
        ax.contour(np.arange(rise.shape[1]), pens, rise, levels=[3.0], colors="red", linewidths=1.2)
    fig.colorbar(mesh, ax=ax, label="rise over the busbar [%]")
    ax.set_xlabel(f"bus (column order, {rise.shape[1]} buses)")
    ax.set_ylabel("PV penetration [%]")
    ax.set_title("DACHCZ worst case (no load, all PV at rated power); red: 3 %")
    return _save(fig, path)


def plot_nodal_capacity(results: dict[str, Any], path: Path) -> Path:
    """Bar chart of the PV each bus can take alone [kWp]."""
    plt = _pyplot()
    nodal = results["nodal_hosting_capacity_kwp"]
    values = np.asarray(list(nodal.values()), dtype=float)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.bar(np.arange(values.size), values, color="tab:blue")
    ax.set_xlabel(f"bus (column order, {values.size} buses)")
    ax.set_ylabel("nodal hosting capacity [kWp]")
    ax.set_title("PV one bus can take alone before any bus rises 3 %")
    return _save(fig, path)
