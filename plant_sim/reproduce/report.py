"""Write ``results.json``, the figures (PNG, matplotlib Agg) and ``report.md`` of a reproduction.

The report puts the paper's value beside ours in every table, embeds every figure, states the variant
(full / quick / smoke) and the settings, and says in plain words where our data differ from the paper's
and which of the paper's qualitative findings do not hold on them. Nothing here feeds back into a run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

#: Figure files, in the order the report embeds them, with their captions.
FIGURES = {
    "losses_vs_penetration.png": "Feeder losses versus PV penetration (closed loop with DR, perfect "
    "forecast), "
    "with the three hosting capacities",
    "grouping_ewh.png": "Increase in energy shed and total cost when the 20 EWHs are controlled in "
    "groups (70 %)",
    "grouping_pv.png": "Increase in energy shed and total cost when the 20 PV units are switched on/off in "
    "groups (70 %)",
    "switching_penalty_switches.png": "EWH switching versus the switching penalty (70 %)",
    "switching_penalty_cost.png": "Increase in energy shed and total cost versus the switching "
    "penalty (70 %)",
    "hot_water_profile.png": "Daily hot-water draw profile (every heater, scaled to 1.03 kWh per household "
    "and day)",
    "feeder_topology.png": "Feeder topology (reference feeder)",
    "pv_forecast_h08.png": "PV forecast issued at 08:00 against the actual (sunniest day, 70 % penetration)",
}


def _fmt(x: object, spec: str = ".2f", none: str = "n/a") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return none
    return format(float(x), spec)


def _json_safe(obj: object) -> object:
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# -------------------------------------------------------------------------------------------- figures
def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, format="png", dpi=110)
    return path


def plot_losses(results: dict, path: Path) -> Path:
    rows = results["losses"]
    p = [r["penetration_pct"] for r in rows]
    y = [r["losses_pct"] for r in rows]
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(p, y, "o-", color="k", label="losses (closed loop, DR)")
    colours = {"dachcz": "tab:blue", "load_correlation": "tab:orange", "dr": "tab:green"}
    names = {"dachcz": "DACHCZ", "load_correlation": "load correlation", "dr": "with DR"}
    for key, val in results["hosting_capacity_pct"].items():
        ax.axvline(
            val, color=colours[key], ls="--", lw=1.2, label=f"hosting capacity {names[key]}: {val:.1f} %"
        )
    ax.axvline(results["min_loss_penetration_pct"], color="0.5", ls=":", lw=1.0, label="minimum losses")
    ax.set_xlabel("PV penetration [%]")
    ax.set_ylabel("losses / energy delivered [%]")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return _save(fig, path)


def plot_grouping(results: dict, kind: str, path: Path) -> Path:
    rows = [r for r in results["grouping"] if r["grouped"] == kind]
    g = [r["n_groups"] for r in rows]
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.add_subplot()
    for key, label, style in (
        ("energy_shed_increase_pct", "energy shed", "o-"),
        ("total_cost_increase_pct", "total cost", "s--"),
    ):
        ax.plot(g, [np.nan if r[key] is None else r[key] for r in rows], style, label=label)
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
    for key, label, style in (
        ("energy_shed_increase_pct", "energy shed", "o-"),
        ("total_cost_increase_pct", "total cost", "s--"),
    ):
        ax.plot(x, [np.nan if r[key] is None else r[key] for r in rows], style, label=label)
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


def draw_figures(results: dict, out: Path) -> list[Path]:
    """Every figure of :data:`FIGURES` into ``out``."""
    from plant_sim.dachcz import kwp_per_household_at_penetration
    from plant_sim.feeder_io import load_reference_feeder
    from plant_sim.feeder_plot import plot_feeder
    from plant_sim.forecast_plot import plot_forecast_at_hour
    from plant_sim.reference_data import load_reference_year

    year = load_reference_year(seed=int(results["settings"]["data_seed"]))
    feeder = load_reference_feeder()
    paths = [plot_losses(results, out / "losses_vs_penetration.png")]
    paths.append(plot_grouping(results, "ewh", out / "grouping_ewh.png"))
    paths.append(plot_grouping(results, "pv", out / "grouping_pv.png"))
    paths.extend(
        plot_switching(results, out / "switching_penalty_switches.png", out / "switching_penalty_cost.png")
    )
    paths.append(plot_hot_water(year.hot_water_profile, 1.03, out / "hot_water_profile.png"))
    plot_feeder(feeder, out / "feeder_topology.png")
    paths.append(out / "feeder_topology.png")
    daily = np.asarray(year.pv_p_kw_per_kwp).reshape(year.n_days, 1440).sum(axis=1)
    d = int(np.argmax(daily))
    data = results["data"]
    kwp_hh = kwp_per_household_at_penetration(
        0.7, data["pv_capacity_factor"], data["consumption_kwh_per_household_year"]
    )
    actual = (
        np.asarray(year.pv_p_kw_per_kwp[d * 1440 : (d + 1) * 1440]) * kwp_hh * float(feeder.households.sum())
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
    return paths


# --------------------------------------------------------------------------------------------- report
def _findings(r: dict) -> list[str]:
    """Plain statements on the paper's qualitative findings, decided from our numbers."""
    hc = r["hosting_capacity_pct"]
    out = []
    gain_lc = hc["dr"] - hc["load_correlation"]
    if gain_lc >= 5.0:
        out.append(
            f"DR raises the hosting capacity {gain_lc:.1f} points above load correlation (paper: "
            "12.8): holds."
        )
    else:
        out.append(
            f"**Does not hold on our data:** DR raises the hosting capacity only {gain_lc:+.1f} "
            "points over load "
            "correlation (paper: +12.8). In our price year the cheapest spot hours often fall at midday in "
            "summer, so the no-DR (spot-only) schedule already heats while the sun shines, and the "
            "DR criterion "
            "also demands zero PV shed (tolerance "
            f"{r['settings']['shed_tolerance_kwh']:g} kWh), which the load-correlation criterion does not."
        )
    fails = [run for run in r["hosting_search"]["dr"]["runs"] if not run["passed"]]
    if fails:
        f0 = min(fails, key=lambda run: run["penetration_pct"])
        if f0["violation_minutes"] == 0 and f0["energy_shed_kwh"] > 0:
            out.append(
                f"The DR search fails on shed, not on voltage: at {f0['penetration_pct']:.2f} % the "
                f"closed loop sheds {f0['energy_shed_kwh']:.3g} kWh to keep the transformer above "
                f"p_min = {r['settings']['p_min_kw']:g} kW while the highest rise is only "
                f"{f0['max_voltage_rise_pu']:.4f} p.u. Our p_min (the least negative backflow of any "
                "minute over 3 %, pooled over 40-100 % penetration, docs/decisions.md #5) is "
                "conservative, so with DR the backflow limit, not the voltage, sets the hosting capacity."
            )
    if hc["dr"] > hc["dachcz"]:
        out.append(
            f"DR raises the hosting capacity above DACHCZ by {hc['dr'] - hc['dachcz']:.1f} points "
            "(paper: 24.2)."
        )
    else:
        out.append("**Does not hold:** the DR hosting capacity is not above the DACHCZ one.")
    loss = {row["penetration_pct"]: row["losses_pct"] for row in r["losses"]}
    l0 = r["losses_pct_at_zero_pv"]
    top = max(loss)
    if loss[top] <= 1.25 * l0:
        out.append(
            f"Losses at {top:.0f} % stay near the no-PV level ({loss[top]:.2f} % vs {l0:.2f} %): holds."
        )
    else:
        out.append(
            f"**Does not hold:** losses at {top:.0f} % ({loss[top]:.2f} %) are well above the no-PV "
            f"level ({l0:.2f} %)."
        )
    g = {(row["grouped"], row["n_groups"]): row for row in r["grouping"]}
    n_min = min(row["n_groups"] for row in r["grouping"])
    ewh, pv = g.get(("ewh", n_min)), g.get(("pv", n_min))
    if (
        ewh
        and pv
        and ewh["energy_shed_increase_pct"] is not None
        and pv["energy_shed_increase_pct"] is not None
    ):
        pv_fast = pv["energy_shed_increase_pct"] > 2 * max(pv["total_cost_increase_pct"] or 0.0, 1e-9)
        out.append(
            f"With {n_min} PV group(s), energy shed rises {pv['energy_shed_increase_pct']:.0f} % and cost "
            f"{_fmt(pv['total_cost_increase_pct'], '.1f')} %: PV grouping raises shed much faster than cost "
            + ("(holds)." if pv_fast else "(**does not hold**).")
        )
        small = abs(ewh["energy_shed_increase_pct"]) < 5 and abs(ewh["total_cost_increase_pct"] or 0) < 5
        out.append(
            ("**Does not hold:** " if small else "")
            + f"With {n_min} EWH group(s), energy shed changes {ewh['energy_shed_increase_pct']:+.1f} % and "
            f"cost {_fmt(ewh['total_cost_increase_pct'], '+.1f')} % (paper: both rise at similar rates)"
            + (": EWH grouping barely matters on our data." if small else ".")
        )
    sw = r["switching_penalty"]
    low = [row for row in sw if row["switches_per_ewh_per_day"] < 4.0]
    if low:
        c = min(row["c_sw_eur"] for row in low)
        out.append(f"A switching penalty of {c:g} EUR brings switching under 4 per EWH and day: holds.")
    else:
        out.append("**Does not hold:** no penalty of the sweep brings switching under 4 per EWH and day.")
    mpc, da = r["mpc_vs_perfect"], r["day_ahead_vs_perfect"]
    if None not in (mpc["energy_shed_increase_pct"], da["energy_shed_increase_pct"]):
        holds = da["energy_shed_increase_pct"] > mpc["energy_shed_increase_pct"]
        if holds and da["energy_shed_increase_pct"] - mpc["energy_shed_increase_pct"] < 5:
            out.append(
                f"Hourly MPC sheds only slightly less than the day-ahead schedule "
                f"({mpc['energy_shed_increase_pct']:.1f} % vs {da['energy_shed_increase_pct']:.1f} %; paper "
                "4.17 % vs 29.61 %): the paper's large gap **does not hold** here."
            )
            return out
        out.append(
            "Hourly MPC sheds less than the day-ahead schedule "
            + ("(holds)." if holds else "(**does not hold**).")
        )
    return out


def write_report(results: dict, out: Path, figures: list[Path]) -> Path:
    """``report.md`` in ``out`` from ``results`` (figures already drawn)."""
    r, paper = results, results["paper"]
    v = r["variant"]
    hc, kwp = r["hosting_capacity_pct"], r["kwp_per_household"]
    st, data = r["settings"], r["data"]
    lines = [
        f"# pvdr reproduction of Li, Borsche, Andersson: PV integration with demand response ({v} variant)",
        "",
    ]
    if v != "full":
        lines += [
            f"> **This is the {v} variant**, not the full reproduction: {'; '.join(st['variant']['notes'])}. "
            f"The sweeps simulate {st['days_simulated']} days per run, the hosting-capacity searches "
            f"{st['search_days_simulated']} and Table II {st['forecast_days_simulated']} "
            "(penetrations are still annual: the kWp per household is set from the whole year's consumption "
            "and PV yield). Hosting capacities found on a subset of days are upper bounds of the "
            "full-year ones "
            "(a day left out can only remove violations).",
            "",
        ]
    lines += [
        "Our numbers differ from the paper's, and are not tuned toward them. The inputs differ: "
        "other load, PV "
        "and price data (an embedded 2015 reference year), a reconstructed feeder (calibrated only to the "
        "paper's stated inputs: DACHCZ 3 % at 0.865 kWp per household, >= 0.96 p.u. at peak), a substituted "
        f"hot-water profile, and a passive peak of {data['passive_peak_kw']:.0f} kW instead of the paper's "
        "220 kVA (the controller's p_max stays 220 kW as the paper states). Where a difference can be "
        "explained it is explained below; the findings section says plainly which qualitative results hold.",
        "",
        "## Table I: PV hosting capacity",
        "",
        "| method | pvdr [%] | paper [%] | pvdr [kWp/household] | paper [kWp/household] |",
        "|---|---:|---:|---:|---:|",
    ]
    names = {"dachcz": "DACHCZ", "load_correlation": "Load correlation", "dr": "Demand response"}
    for key in ("dachcz", "load_correlation", "dr"):
        lines.append(
            f"| {names[key]} | {hc[key]:.2f} | {paper['hosting_capacity_pct'][key]:.2f} | {kwp[key]:.3f} | "
            f"{paper['kwp_per_household'][key]:.3f} |"
        )
    srch = r["hosting_search"]
    lines += [
        "",
        f"Searches: k-section with {st['search_points_per_round']} penetrations per round to "
        f"{st['variant']['resolution_pct']:g} percentage points; load correlation bracket "
        f"[{srch['load_correlation']['lo_pct']:.2f}, {_fmt(srch['load_correlation']['hi_pct'])}] % in "
        f"{srch['load_correlation']['rounds']} rounds, DR bracket [{srch['dr']['lo_pct']:.2f}, "
        f"{_fmt(srch['dr']['hi_pct'])}] % in {srch['dr']['rounds']} rounds. DACHCZ: zero load, every PV at "
        f"rated power, {data['dachcz_kwp_per_bus']:.2f} kWp per bus. Load correlation: EWHs on the no-DR "
        "(spot-only) schedule, guard off, zero minutes over 3 %. DR: closed loop, perfect forecast, "
        "guard on, "
        f"zero minutes over 3 % and PV shed <= {st['shed_tolerance_kwh']:g} kWh.",
        "",
        "## Losses",
        "",
        "| quantity | pvdr | paper |",
        "|---|---:|---:|",
        f"| losses at 0 % PV [% of energy delivered] | {r['losses_pct_at_zero_pv']:.2f} | "
        f"{paper['losses_pct_at_zero_pv']:.2f} |",
        f"| penetration of minimum losses [%] | {r['min_loss_penetration_pct']:.1f} | "
        f"{paper['min_loss_penetration_pct']:.1f} |",
        f"| DR first sheds PV above [%] (highest loss-grid point without shed) | "
        f"{r['dr_sheds_above_pct']:.0f} | "
        f"about {paper['dr_first_needed_above_pct']:.0f} (DR first needed) |",
        "",
        "| penetration [%] | losses [%] | PV shed [kWh] | minutes over 3 % |",
        "|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {row['penetration_pct']:.0f} | {row['losses_pct']:.3f} | {row['energy_shed_kwh']:.1f} | "
        f"{row['violation_minutes']} |"
        for row in r["losses"]
    ]
    lines += [
        "",
        "Our losses at 0 % PV are lower than the paper's mainly because our passive peak is "
        f"{data['passive_peak_kw']:.0f} kW, not 220 kVA: losses grow with the square of the current.",
        "",
        "## Grouping at 70 % penetration (perfect forecast)",
        "",
        "| grouped | groups | PV control | shed [kWh] | total cost [EUR] | shed increase [%] | cost "
        "increase [%] |",
        "|---|---:|---|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {row['grouped'].upper()} | {row['n_groups']} | {row['pv_control']} | "
        f"{row['energy_shed_kwh']:.1f} | "
        f"{row['total_cost_eur']:.2f} | {_fmt(row['energy_shed_increase_pct'], '.1f')} | "
        f"{_fmt(row['total_cost_increase_pct'], '.2f')} |"
        for row in r["grouping"]
    ]
    lines += [
        "",
        "The paper gives this study as figures only (EWH grouping: shed and cost rise at similar rates; PV "
        "grouping: shed rises much faster than cost).",
        "",
        "## Switching penalty at 70 % penetration (perfect forecast)",
        "",
        f"One heater's step (4.5 kW for 10 min) shed costs {st['one_heater_step_shed_cost_eur']:.3f} EUR at "
        f"c_shed = {st['c_shed_eur_per_kwh']} EUR/kWh.",
        "",
        "| c_sw [EUR] | switches per EWH per day | shed [kWh] | total cost [EUR] | shed increase [%] | "
        "cost increase [%] |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {row['c_sw_eur']:g} | {row['switches_per_ewh_per_day']:.2f} | {row['energy_shed_kwh']:.1f} | "
        f"{row['total_cost_eur']:.2f} | {_fmt(row['energy_shed_increase_pct'], '.1f')} | "
        f"{_fmt(row['total_cost_increase_pct'], '.2f')} |"
        for row in r["switching_penalty"]
    ]
    lines += [
        "",
        f"No DR (heating at the cheapest spot prices, PV ignored): "
        f"**{r['no_dr_switches_per_ewh_per_day']:.2f}** "
        f"switches per EWH per day (paper: {paper['no_dr_switches_per_ewh_per_day']}).",
        "",
        "## Table II: forecast inaccuracy",
        "",
        "| mode | shed increase, pvdr [%] | paper [%] | cost increase, pvdr [%] | paper [%] |",
        "|---|---:|---:|---:|---:|",
    ]
    for key, label in (
        ("mpc_vs_perfect", "Hourly forecast updates (MPC)"),
        ("day_ahead_vs_perfect", "Day-ahead"),
    ):
        t = r[key]
        lines.append(
            f"| {label} | {_fmt(t['energy_shed_increase_pct'])} | "
            f"{paper[key]['energy_shed_increase_pct']:.2f} | "
            f"{_fmt(t['total_cost_increase_pct'])} | {paper[key]['total_cost_increase_pct']:.2f} |"
        )
    lines += [
        "",
        f"The values above are at {r['mpc_vs_perfect']['at_penetration_pct']:.0f} % penetration, mean over "
        f"{len(st['variant']['forecast_seeds'])} forecast-error seeds. Per penetration (mean, standard "
        "deviation and range over the seeds):",
        "",
        "| penetration [%] | mode | shed increase [%] (std; min..max) | shed increase [kWh] | cost "
        "increase [%] "
        "(std; min..max) |",
        "|---:|---|---|---:|---|",
    ]
    for pp in r["mpc_vs_perfect"]["per_penetration"]:
        for mode in ("mpc", "day_ahead"):
            m = pp[mode]
            s, c = m["energy_shed_increase_spread"], m["total_cost_increase_spread"]
            lines.append(
                f"| {pp['penetration_pct']:.2f} | {mode} | {_fmt(s['mean'])} ({_fmt(s['std'])}; "
                f"{_fmt(s['min'])}.."
                f"{_fmt(s['max'])}) | {m['energy_shed_increase_kwh']:.1f} | {_fmt(c['mean'])} "
                f"({_fmt(c['std'])}; "
                f"{_fmt(c['min'])}..{_fmt(c['max'])}) |"
            )
    lines += [
        "",
        "At the DR hosting capacity the perfect-forecast run sheds (almost) nothing by definition, so a "
        "relative increase of energy shed is undefined there (n/a); the absolute increase in kWh is given.",
        "",
        "## Findings of the paper on our data",
        "",
    ]
    lines += [f"- {s}" for s in _findings(r)]
    ans = r.get("controller_answers")
    if ans and ans["answers"]:
        src = ", ".join(f"{k} {v}" for k, v in sorted(ans["by_source"].items()))
        lines += [
            "",
            "## Controller answers",
            "",
            f"Over {ans['runs']} closed-loop runs the controller gave {ans['answers']} plans: {src} "
            f"({100 * ans['optimal_share']:.2f} % proven optimal); {ans['runs_with_fallback']} run(s) used "
            "the service's fallback at least once. `incumbent` is the best plan at the solver's wall-clock "
            "limit (set by the answer deadline, 30 s in-process), so those plans, and the numbers that "
            "depend on them, vary with the machine's speed and load; `previous_plan` and `safe_rule` are "
            "fallbacks, not optimisations. Table II's per-seed rows in results.json list each run's sources.",
        ]
    lines += ["", "## Figures", ""]
    for p in figures:
        lines += [f"![{FIGURES.get(p.name, p.name)}]({p.name})", "", f"*{FIGURES.get(p.name, p.name)}*", ""]
    run = r["run"]
    lines += [
        "## Settings",
        "",
        f"- variant: **{v}**; days simulated per task: {st['days_simulated']} (blocks "
        f"{st['variant']['blocks']}); kept days in the data: {data['kept_days']}",
        f"- p_min_kw = {st['p_min_kw']:g} kW (derived by `pvdr feeder-report`), p_max_kw = "
        f"{st['p_max_kw']:g} kW, "
        f"c_shed = {st['c_shed_eur_per_kwh']} EUR/kWh, data seed {st['data_seed']}",
        f"- PV capacity factor {100 * data['pv_capacity_factor']:.2f} %, consumption "
        f"{data['consumption_kwh_per_household_year']:.0f} kWh per household and year",
        f"- loss grid {st['variant']['loss_penetrations_pct']} %, groups {st['variant']['n_groups']}, "
        f"c_sw {st['variant']['c_sw_eur']} EUR, forecast seeds {st['variant']['forecast_seeds']}",
        f"- engine: {run.get('engine', '?')} with {run.get('workers', '?')} worker(s); "
        f"{run['tasks_run']} tasks run, "
        f"{run['tasks_cached']} from the cache; wall time {run['wall_seconds']:.0f} s; code version "
        f"`{str(run.get('code_version', ''))[:12]}`",
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def write_all(results: dict, out: Path) -> dict[str, Path]:
    """``results.json``, every figure and ``report.md`` into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    figures = draw_figures(results, out)
    (out / "results.json").write_text(json.dumps(_json_safe(results), indent=2))
    report = write_report(results, out, figures)
    return {"results": out / "results.json", "report": report, **{p.stem: p for p in figures}}


def reproduce_to(
    out: Path,
    variant: str = "full",
    *,
    engine: str = "dask",
    workers: int | None = None,
    scheduler_address: str | None = None,
    cache_dir: Path | None = None,
    settings=None,
    on_task=None,
    say=None,
) -> dict[str, Path]:
    """Run the reproduction ``variant`` on an engine through the cache and write everything into ``out``.

    Parameters
    ----------
    out : output directory (``results.json``, ``report.md``, the PNGs; the cache in ``out/cache``).
    variant : ``full``, ``quick`` or ``smoke``.
    engine, workers, scheduler_address : see :func:`plant_sim.reproduce.engine.make_engine`.
    cache_dir : the result cache (default ``out/cache``).
    settings : :class:`plant_sim.reproduce.pipeline.Settings`.
    on_task : ``on_task(task, result, cached)`` after every task (progress).
    say : ``say(message)`` at every round (progress).
    """
    import time

    from plant_sim.reproduce.cache import CachedRunner, ResultCache
    from plant_sim.reproduce.engine import make_engine
    from plant_sim.reproduce.pipeline import reproduce
    from plant_sim.reproduce.scenarios import code_version

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    version = code_version()
    cache = ResultCache(cache_dir if cache_dir is not None else out / "cache", version)
    t0 = time.perf_counter()
    with make_engine(engine, workers, scheduler_address) as eng:
        runner = CachedRunner(eng, cache, on_done=on_task)
        results = reproduce(variant, runner, settings, say)
        results["run"].update(
            engine=eng.name if scheduler_address is None else f"dask @ {scheduler_address}",
            workers=eng.n_workers,
            code_version=version,
        )
    results["run"]["wall_seconds"] = time.perf_counter() - t0
    return write_all(results, out)
