"""Figure of the PV minute models: one bus against the feeder mean for one day (matplotlib, Agg).

Uses :class:`matplotlib.figure.Figure` directly (no ``pyplot`` state), so it renders with the Agg canvas
on any machine and never opens a window.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from plant_sim.timebase import MINUTES_PER_DAY


def plot_pv_minute_models(
    pv_by_model: Mapping[str, np.ndarray],
    day_index: int,
    bus: int = 0,
    path: str | Path | None = None,
    title: str | None = None,
    pv15_kw_per_kwp: np.ndarray | None = None,
) -> Figure:
    """One panel per model: the minute PV of one bus and of the feeder mean on one day.

    Parameters
    ----------
    pv_by_model : mapping of str to numpy.ndarray
        Minute PV per kWp of every bus for each model, each of shape (n_days * 1440, n_bus) [kW/kWp].
    day_index : int
        Day to show, ``0 <= day_index < n_days``.
    bus : int
        Column of the bus shown [-].
    path : str or pathlib.Path, optional
        If given, the figure is saved there as PNG.
    title : str, optional
        Figure title.
    pv15_kw_per_kwp : numpy.ndarray, optional
        15-minute means, shape (n_days * 96,) [kW/kWp]; drawn as steps in every panel when given.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (one axes per model, shared axes).
    """
    if not pv_by_model:
        raise ValueError("pv_by_model must hold at least one model")
    t_h = (np.arange(MINUTES_PER_DAY) + 0.5) / 60.0
    day = slice(day_index * MINUTES_PER_DAY, (day_index + 1) * MINUTES_PER_DAY)
    fig = Figure(figsize=(8.0, 2.3 * len(pv_by_model) + 0.6), layout="constrained")
    axes = fig.subplots(len(pv_by_model), 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    for ax, (name, x) in zip(axes, pv_by_model.items(), strict=True):
        a = np.asarray(x, dtype=np.float64)
        n_days = a.shape[0] // MINUTES_PER_DAY
        if a.ndim != 2 or a.shape[0] % MINUTES_PER_DAY or not 0 <= day_index < n_days:
            raise ValueError(
                f"{name}: need shape (n_days * 1440, n_bus) covering day {day_index}, got {a.shape}"
            )
        if not 0 <= bus < a.shape[1]:
            raise ValueError(f"bus must be in 0..{a.shape[1] - 1}, got {bus}")
        if pv15_kw_per_kwp is not None:
            m15 = np.asarray(pv15_kw_per_kwp, dtype=np.float64)[day_index * 96 : (day_index + 1) * 96]
            ax.step(np.arange(96) / 4.0, m15, where="post", color="0.55", lw=0.9, label="15-min mean")
        ax.plot(t_h, a[day, bus], color="tab:orange", lw=0.7, label=f"bus {bus + 1} (1 min)")
        ax.plot(
            t_h, a[day].mean(axis=1), color="tab:blue", lw=1.2, label=f"feeder mean of {a.shape[1]} buses"
        )
        ax.set_title(name, loc="left", fontsize=10)
        ax.set_ylabel("PV [kW/kWp]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=8, ncols=3)
    axes[-1].set_xlabel("time of day, local standard time [h]")
    axes[-1].set_xlim(4.0, 20.0)
    axes[-1].set_xticks(np.arange(4, 21, 2))
    if title:
        fig.suptitle(title, fontsize=11)
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
