"""The reproduction's figures (PNG, matplotlib's object API, no global state) from ``results``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from plant_sim.timebase import MINUTES_PER_DAY

FIGURES = {
    "losses_vs_penetration.png": "Feeder losses versus PV penetration (closed loop with DR, perfect "
    "forecast, guard on), with the hosting capacities (DACHCZ, load correlation, the three DR numbers)",
    "dr_shed_and_violations.png": "Closed loop with DR (perfect forecast, guard on): PV shed as a share of "
    "the available PV and minutes over the 3 % rise at every evaluated penetration, with the curtailment "
    "limit (headline PV model dark, the sensitivities lighter)",
    "grouping_ewh.png": "Increase in energy shed and total cost when the 20 EWHs are controlled in "
    "groups (70 %)",
    "grouping_pv.png": "Increase in energy shed and total cost when the 20 PV units are switched on/off in "
    "groups (70 %)",
    "switching_penalty_switches.png": "EWH switching versus the switching penalty (70 %)",
    "switching_penalty_cost.png": "Increase in energy shed and total cost versus the switching "
    "penalty (70 %)",
    "hot_water_profile.png": "Daily hot-water draw profile (every heater, scaled to the headline "
    "configuration's kWh per household and day)",
    "feeder_topology.png": "Feeder topology (reference feeder)",
    "pv_forecast_h08.png": "PV forecast issued at 08:00 against the actual (sunniest day, 70 % penetration)",
}

#: Figures drawn only when their study ran (``pvdr reproduce --forecast-uncertainty``).
OPTIONAL_FIGURES = {
    "forecast_uncertainty.png": "Increase in energy shed against increase in total cost over perfect "
    "forecast per controller mode (seed mean and standard deviation), with known and learned hot-water "
    "demand, at 70 % and at the DR hosting capacity",
}


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, format="png", dpi=110)
    return path


#: Names, colours and line styles of the hosting capacities in the report and the figures.
HC_NAMES = {
    "dachcz": "DACHCZ",
    "load_correlation": "load correlation",
    "dr": "DR (shed <= curtailment limit)",
    "dr_voltage_only": "DR, voltage only (paper's wording)",
    "dr_without_curtailment": "DR without curtailment",
}
HC_STYLE = {
    "dachcz": ("tab:blue", "--"),
    "load_correlation": ("tab:orange", "--"),
    "dr": ("tab:green", "-"),
    "dr_voltage_only": ("tab:green", ":"),
    "dr_without_curtailment": ("tab:olive", "-."),
}


def plot_losses(results: dict, path: Path) -> Path:
    rows = results["losses"]
    p = [r["penetration_pct"] for r in rows]
    y = [r["losses_pct"] for r in rows]
    fig = Figure(figsize=(7.0, 4.4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(p, y, "o-", color="k", label="losses (closed loop, DR)")
    for key, val in results["hosting_capacity_pct"].items():
        colour, ls = HC_STYLE.get(key, ("0.3", "--"))
        ax.axvline(val, color=colour, ls=ls, lw=1.2, label=f"{HC_NAMES.get(key, key)}: {val:.1f} %")
    ax.axvline(results["min_loss_penetration_pct"], color="0.5", ls=":", lw=1.0, label="minimum losses")
    ax.set_xlabel("PV penetration [%]")
    ax.set_ylabel("losses / energy delivered [%]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return _save(fig, path)


def _dr_runs(entry: dict) -> list[dict]:
    return sorted(entry["hosting_search"]["dr"]["runs"], key=lambda r: r["penetration_pct"])


def plot_dr_shed_and_violations(results: dict, path: Path) -> Path:
    """PV shed [% of available] and minutes over 3 % against penetration, every evaluated DR point."""
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax_shed, ax_v = fig.subplots(2, 1, sharex=True)
    head = results["pv_minute_model"]
    others = [(f"{m}", e, "-") for m, e in results["sensitivity"]["pv_minute_model"].items() if m != head] + [
        (f"{head}, {f} kWh/day", e, "--")
        for f, e in results["sensitivity"]["flexible_energy_kwh_per_day"].items()
        if e["flexible_energy_kwh_per_day"] != results["flexible_energy_kwh_per_day"]
    ]
    light = ["tab:purple", "tab:brown", "tab:cyan", "tab:pink", "tab:gray"]
    for i, (label, entry, ls) in enumerate(others):
        runs = _dr_runs(entry)
        x = [r["penetration_pct"] for r in runs]
        kw = {"color": light[i % len(light)], "alpha": 0.5, "ls": ls, "marker": ".", "lw": 1.0}
        ax_shed.plot(x, [r["shed_pct_of_available"] for r in runs], label=label, **kw)
        ax_v.plot(x, [r["violation_minutes"] for r in runs], label=label, **kw)
    runs = _dr_runs(results)
    x = [r["penetration_pct"] for r in runs]
    ax_shed.plot(x, [r["shed_pct_of_available"] for r in runs], "o-", color="k", label=f"{head} (headline)")
    ax_v.plot(x, [r["violation_minutes"] for r in runs], "o-", color="k", label=f"{head} (headline)")
    limit = results["curtailment_limit_pct"]
    ax_shed.axhline(limit, color="tab:red", ls="--", lw=1.2, label=f"curtailment limit {limit:g} %")
    for ax in (ax_shed, ax_v):
        for key in ("dr", "dr_voltage_only", "dr_without_curtailment"):
            colour, ls = HC_STYLE[key]
            val = results["hosting_capacity_pct"][key]
            ax.axvline(
                val,
                color=colour,
                ls=ls,
                lw=1.0,
                label=f"{HC_NAMES[key]}: {val:.1f} %" if ax is ax_shed else None,
            )
        ax.grid(alpha=0.3)
    ax_shed.set_ylabel("PV shed [% of available]")
    ax_shed.set_ylim(bottom=0)
    top = max(
        [1.0]
        + [float(r["violation_minutes"]) for e in [results] + [o[1] for o in others] for r in _dr_runs(e)]
    )
    ax_v.set_yscale("symlog", linthresh=1.0)
    ax_v.set_ylim(0, 10 ** math.ceil(math.log10(2.0 * top)))
    ax_v.set_ylabel("minutes over 3 % rise")
    ax_v.set_xlabel("PV penetration [%]")
    ax_shed.legend(fontsize="x-small", ncol=2)
    return _save(fig, path)


def _plot_increases(ax: Axes, x: list, rows: list[dict]) -> None:
    """The energy-shed and total-cost increases of ``rows`` against ``x`` (an undefined one as a gap)."""
    for key, label, style in (
        ("energy_shed_increase_pct", "energy shed", "o-"),
        ("total_cost_increase_pct", "total cost", "s--"),
    ):
        ax.plot(x, [np.nan if r[key] is None else r[key] for r in rows], style, label=label)


def plot_grouping(results: dict, kind: str, path: Path) -> Path:
    rows = [r for r in results["grouping"] if r["grouped"] == kind]
    g = [r["n_groups"] for r in rows]
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.add_subplot()
    _plot_increases(ax, g, rows)
    ax.set_xscale("log")
    ax.set_xticks(g, [str(x) for x in g])
    ax.invert_xaxis()
    ax.set_xlabel(f"number of {'EWH' if kind == 'ewh' else 'PV'} groups")
    ax.set_ylabel("increase over individual control [%]")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_switching(results: dict, path_sw: Path, path_cost: Path) -> tuple[Path, Path]:
    rows = results["switching_penalty"]
    x = [max(r["c_sw_eur"], 1e-3) for r in rows]
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(x, [r["switches_per_ewh_per_day"] for r in rows], "o-", label="with DR (perfect forecast)")
    ax.axhline(results["no_dr_switches_per_ewh_per_day"], color="tab:red", ls="--", label="no DR, spot only")
    ax.axhline(2.0, color="0.5", ls=":", label="nominal (one on, one off)")
    ax.set_xscale("log")
    ax.set_xlabel("switching penalty c_sw [EUR per action] (0 drawn at 0.001)")
    ax.set_ylabel("switches per EWH per day")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path_sw)
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.add_subplot()
    _plot_increases(ax, x, rows)
    ax.set_xscale("log")
    ax.set_xlabel("switching penalty c_sw [EUR per action] (0 drawn at 0.001)")
    ax.set_ylabel("increase over c_sw = 0 [%]")
    ax.grid(alpha=0.3)
    ax.legend()
    return path_sw, _save(fig, path_cost)


def plot_hot_water(profile_frac_1min: np.ndarray, kwh_per_household_day: float, path: Path) -> Path:
    prof = np.asarray(profile_frac_1min, dtype=float)
    hourly = prof.reshape(24, 60).sum(axis=1) * kwh_per_household_day  # kWh per household per hour
    fig = Figure(figsize=(7.0, 3.8), layout="constrained")
    ax = fig.add_subplot()
    ax.bar(np.arange(24) + 0.5, hourly, width=0.9, color="tab:blue")
    ax.set_xlim(0, 24)
    ax.set_xticks(range(0, 25, 3))
    ax.set_xlabel("hour of day")
    ax.set_ylabel("hot-water draw [kWh per household per h]")
    ax.grid(alpha=0.3, axis="y")
    return _save(fig, path)


#: Labels and markers of the forecast-uncertainty modes.
UNCERTAINTY_LABELS = {
    "day_ahead": ("day-ahead", "s"),
    "mpc": ("MPC (deterministic)", "o"),
    "scenario_mpc": ("scenario MPC", "^"),
    "chance_mpc": ("chance-constrained MPC", "D"),
    "robust_mpc": ("robust MPC", "v"),
    "mpc_realtime_shed": ("MPC, real-time shed (ablation)", "P"),
    "perfect_realtime_shed": ("perfect, real-time shed", "*"),
}


def plot_forecast_uncertainty(results: dict, path: Path) -> Path:
    """Shed increase against cost increase over perfect, one marker per mode, penetration and demand."""
    fu = results["forecast_uncertainty"]
    pens = fu["penetration_pct"]
    fig = Figure(figsize=(6.4 * len(pens), 4.8))
    axes = fig.subplots(1, len(pens), squeeze=False)[0]
    for ax, (key, pct) in zip(axes, pens.items(), strict=True):
        for i, (mode, (label, marker)) in enumerate(UNCERTAINTY_LABELS.items()):
            if mode not in fu:
                continue
            for demand, fill in (("known", "full"), ("learned", "none")):
                e = fu[mode][key][demand]
                x, y = e["total_cost_increase_pct"], e["energy_shed_increase_pct"]
                if x["mean"] is None or y["mean"] is None:
                    continue
                ax.errorbar(
                    x["mean"], y["mean"], xerr=x["std"], yerr=y["std"], marker=marker, fillstyle=fill,
                    color=f"C{i}", linestyle="none", capsize=3, label=f"{label}, {demand} demand",
                )  # fmt: skip
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.set_xlabel("total cost increase over perfect [%]")
        ax.set_ylabel("energy shed increase over perfect [%]")
        ax.set_title(f"{'70 %' if key == '70' else 'DR hosting capacity'} ({pct:.1f} %)")
        ax.grid(True, alpha=0.3)
    axes[-1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    return _save(fig, path)


def draw_figures(results: dict, out: Path) -> list[Path]:
    """Every figure of :data:`FIGURES` into ``out``."""
    from plant_sim.grid.feeder_io import load_reference_feeder
    from plant_sim.inputs.feeder_year import UserFiles, year_on_feeder
    from plant_sim.plots.feeder import plot_feeder
    from plant_sim.plots.forecast import plot_forecast_at_hour
    from plant_sim.studies.dachcz import kwp_per_household_at_penetration

    own = results["settings"].get("user_files")
    year = year_on_feeder(
        None,
        seed=int(results["settings"]["data_seed"]),
        pv_minute_model=str(results["settings"].get("pv_minute_model", "wvm")),
        files=UserFiles.from_description(own) if own else None,
    )
    feeder = load_reference_feeder()
    paths = [plot_losses(results, out / "losses_vs_penetration.png")]
    paths.append(plot_dr_shed_and_violations(results, out / "dr_shed_and_violations.png"))
    paths.append(plot_grouping(results, "ewh", out / "grouping_ewh.png"))
    paths.append(plot_grouping(results, "pv", out / "grouping_pv.png"))
    paths.extend(
        plot_switching(results, out / "switching_penalty_switches.png", out / "switching_penalty_cost.png")
    )
    from plant_sim.reproduce.pipeline import flex_key

    demand = float(
        results["sensitivity"]["flexible_energy_kwh_per_day"][
            flex_key(results["flexible_energy_kwh_per_day"])
        ]["ewh_demand_kwh_per_household_day"]
    )
    paths.append(plot_hot_water(year.hot_water_profile, demand, out / "hot_water_profile.png"))
    plot_feeder(feeder, out / "feeder_topology.png")
    paths.append(out / "feeder_topology.png")
    daily = np.asarray(year.pv_p_kw_per_kwp).reshape(year.n_days, MINUTES_PER_DAY).sum(axis=1)
    d = int(np.argmax(daily))
    data = results["data"]
    kwp_hh = kwp_per_household_at_penetration(
        0.7, data["pv_capacity_factor"], data["consumption_kwh_per_household_year"]
    )
    actual = (
        np.asarray(year.pv_p_kw_per_kwp[d * MINUTES_PER_DAY : (d + 1) * MINUTES_PER_DAY])
        * kwp_hh
        * float(feeder.households.sum())
    )
    plot_forecast_at_hour(
        actual,
        0,
        day_index=d,
        hour=8,
        path=out / "pv_forecast_h08.png",
        title=f"PV forecast issued at 08:00, {str(year.day_start[d])[:10]} (feeder total, 70 %)",
    )
    paths.append(out / "pv_forecast_h08.png")
    if "penetration_pct" in results.get("forecast_uncertainty", {}):
        paths.append(plot_forecast_uncertainty(results, out / "forecast_uncertainty.png"))
    return paths


# --------------------------------------------------------------------------------------------- report
#: How the closed loop's real-time guard acts (every closed-loop table says it ran with it).
