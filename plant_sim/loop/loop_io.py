"""Writers of closed-loop results: per-minute Parquet, ``summary.json`` and plots (the I/O edge)."""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import numpy as np

from plant_sim.loop.closed_loop import LoopResult
from plant_sim.timebase import MINUTES_PER_DAY


def minute_table(res: LoopResult):  # -> pandas.DataFrame
    """Per-minute results as a DataFrame (feeder totals, voltages, group SoC), units in the column names."""
    plant = res.plant
    import pandas as pd

    t = res.minute_times
    cols = {
        "price_eur_per_mwh": res.price_eur_per_mwh,
        "p_load_kw": res.p_load_kw.sum(axis=1),
        "ewh_p_kw": plant.ewh_p_kw.sum(axis=1),
        "ewh_guard_p_kw": (plant.ewh_p_kw * plant.ewh_guard_on).sum(axis=1),
        "n_ewh_guard_on": plant.ewh_guard_on.sum(axis=1),
        "pv_avail_kw": plant.pv_avail_kw.sum(axis=1),
        "pv_kw": plant.pv_kw.sum(axis=1),
        "shed_planned_kw": plant.shed_planned_kw.sum(axis=1),
        "shed_realtime_kw": plant.shed_realtime_kw.sum(axis=1),
        "p_transformer_kw": plant.p_transformer_kw,
        "p_loss_kw": plant.p_loss_kw,
        "v_max_pu": plant.v_max_pu,
        "v_min_pu": plant.v_min_pu,
        "v_rise_max_pu": plant.v_rise_max_pu,
        "n_nodes_over_limit": plant.n_nodes_over_limit,
        "unmet_hot_water_kwh": plant.unmet_hot_water_kwh.sum(axis=1),
    }
    for g in range(res.group_soc_kwh.shape[1]):
        cols[f"ewh_group_{g + 1:02d}_soc_kwh"] = res.group_soc_kwh[1:, g]
    df = pd.DataFrame(cols)
    # Local standard time with its fixed offset (docs/decisions.md #1).
    tz = dt.timezone(dt.timedelta(minutes=res.utc_offset_min))
    df.index = pd.DatetimeIndex(t).tz_localize(tz)
    df.index.name = "time"
    return df


def write_results(res: LoopResult, summary: dict[str, object], out: Path) -> list[Path]:
    """Write ``minutes.parquet``, ``summary.json`` and the plots into ``out``; return the paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    parquet = out / "minutes.parquet"
    minute_table(res).to_parquet(parquet)
    paths.append(parquet)
    js = out / "summary.json"
    js.write_text(json.dumps(summary, indent=2) + "\n")
    paths.append(js)
    paths.extend(plot_results(res, out))
    paths.append(plot_forecast(res, out))
    return paths


def plot_forecast(res: LoopResult, out: Path, hour: int = 8) -> Path:
    """The PV forecast issued at ``hour`` against the actual, on the run's sunniest day (paper Fig. 3)."""
    from plant_sim.plots.forecast import plot_forecast_at_hour

    d = sunniest_day(res)
    sl = slice(d * MINUTES_PER_DAY, (d + 1) * MINUTES_PER_DAY)
    actual = res.plant.pv_avail_kw[sl].sum(axis=1)
    day_index = res.scenario.start_day + d
    path = out / f"pv_forecast_h{hour:02d}.png"
    plot_forecast_at_hour(
        actual,
        res.scenario.seed,
        day_index=day_index,
        hour=hour,
        params=res.scenario.forecast,
        path=path,
        title=f"PV forecast issued at {hour:02d}:00, {str(res.minute_times[sl][0])[:10]}",
    )
    return path


def sunniest_day(res: LoopResult) -> int:
    """Index (within the run) of the day with the most PV energy."""
    n_days = res.plant.pv_avail_kw.shape[0] // MINUTES_PER_DAY
    daily = res.plant.pv_avail_kw.sum(axis=1).reshape(n_days, MINUTES_PER_DAY).sum(axis=1)
    return int(np.argmax(daily))


def plot_results(res: LoopResult, out: Path) -> list[Path]:
    """The summer-day power plot and the EWH group SoC plot (PNG)."""
    plant = res.plant
    from matplotlib.figure import Figure

    d = sunniest_day(res)
    sl = slice(d * MINUTES_PER_DAY, (d + 1) * MINUTES_PER_DAY)
    h = np.arange(MINUTES_PER_DAY) / 60.0
    sc = res.scenario
    fig = Figure(figsize=(11, 7), constrained_layout=True)
    ax, axv = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    ax.plot(h, plant.pv_avail_kw[sl].sum(axis=1), color="goldenrod", lw=1, label="PV available")
    ax.plot(h, plant.pv_kw[sl].sum(axis=1), color="orange", lw=1, label="PV fed in")
    ax.plot(h, res.p_load_kw[sl].sum(axis=1), color="tab:blue", lw=1, label="passive load")
    ax.plot(h, plant.ewh_p_kw[sl].sum(axis=1), color="tab:red", lw=1, label="EWH power")
    ax.plot(h, plant.p_transformer_kw[sl], color="black", lw=1.2, label="transformer power")
    ax.axhline(sc.p_min_kw, color="black", ls="--", lw=0.8, label=f"p_min {sc.p_min_kw:.0f} kW")
    ax.axhline(sc.p_max_kw, color="grey", ls="--", lw=0.8, label=f"p_max {sc.p_max_kw:.0f} kW")
    ax.set_ylabel("power [kW]")
    day = str(res.minute_times[sl][0])[:10]
    ax.set_title(f"{sc.mode}, {100 * sc.penetration:.0f} % PV penetration, {day}")
    ax.legend(loc="upper left", fontsize=8, ncols=2)
    ax.grid(alpha=0.3)
    axv.plot(h, 100 * plant.v_rise_max_pu[sl], color="tab:purple", lw=1)
    axv.axhline(3.0, color="red", ls="--", lw=0.8, label="3 % limit")
    axv.set_ylabel("max rise [%]")
    axv.set_xlabel("hour of the day (local standard time)")
    axv.set_xticks(range(0, 25, 3))
    axv.legend(loc="upper left", fontsize=8)
    axv.grid(alpha=0.3)
    p1 = out / "summer_day.png"
    fig.savefig(p1, dpi=110)

    fig2 = Figure(figsize=(11, 4), constrained_layout=True)
    ax2 = fig2.subplots()
    n_days = plant.pv_avail_kw.shape[0] // MINUTES_PER_DAY
    t_h = np.arange(res.group_soc_kwh.shape[0]) / 60.0
    cap = [res.soc_max_kwh[np.asarray(m)].sum() for m in res.ewh_groups]
    for g in range(res.group_soc_kwh.shape[1]):
        frac = res.group_soc_kwh[:, g] / cap[g] if cap[g] > 0 else res.group_soc_kwh[:, g]
        ax2.plot(t_h, 100 * frac, lw=0.8)
    ax2.set_ylabel("EWH group SoC [% of capacity]")
    ax2.set_xlabel(f"hour of the run ({n_days} days)")
    ax2.set_ylim(-2, 102)
    ax2.grid(alpha=0.3)
    ax2.set_title(f"state of charge of the {res.group_soc_kwh.shape[1]} EWH groups")
    p2 = out / "ewh_soc.png"
    fig2.savefig(p2, dpi=110)
    return [p1, p2]
