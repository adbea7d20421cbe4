"""``report.md`` of a reproduction, from its ``results`` (the figures: :mod:`plant_sim.reproduce.figures`;
running and writing everything: :mod:`plant_sim.reproduce.run`).

The report puts the paper's value beside ours in every table, embeds every figure, states the variant
(full / quick / smoke), the settings and which PV minute model and guard each table used, lists every
point the hosting-capacity searches evaluated, and says in plain words, from the numbers, where DR's gain
comes from, what limits it, and which of the paper's qualitative findings hold on our data. The text
builders (:func:`table1_lines`, :func:`dr_findings`, :func:`grouping_explanations`, ...) are pure
functions of ``results``. Nothing here feeds back into a run.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from plant_sim.reproduce.figures import FIGURES, HC_NAMES, OPTIONAL_FIGURES, UNCERTAINTY_LABELS


def _fmt(x: Any, spec: str = ".2f", none: str = "n/a") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return none
    return format(float(x), spec)


GUARD_ON = (
    "guard on (when the backflow passes p_min in a minute it first switches on heaters that are off and "
    "not full, and sheds PV only for what they cannot absorb)"
)
GUARD_OFF = "guard off (nothing touches PV; violations counted)"

#: DR's gain over load correlation that counts as "well above" (the paper: 12.8 points) [points].
WELL_ABOVE_POINTS = 5.0

#: A coarser control that sheds this much less than a finer one is explained [kWh].
_BEATS_KWH = 0.05


def _head_flex(r: dict) -> str:
    from plant_sim.reproduce.pipeline import flex_key

    return flex_key(r["flexible_energy_kwh_per_day"])


def _ok(flag: bool) -> str:
    return "pass" if flag else "**FAIL**"


def _shed_at(point: dict | None) -> tuple[str, str]:
    """(shed % of available, shed kWh) at an evaluated point, or zero PV when there is none."""
    if point is None:
        return "0 (zero PV)", "0"
    return f"{point['shed_pct_of_available']:.2f}", f"{point['energy_shed_kwh']:.1f}"


def _split(row: dict) -> str:
    return (
        f"planned {row['energy_shed_planned_kwh']:.1f} kWh, guard {row['energy_shed_realtime_kwh']:.1f} "
        f"kWh, guard heater energy {row['guard_heater_energy_kwh']:.1f} kWh"
    )


def _p_min_text(p: dict) -> str:
    if not p:
        return "n/a"
    if p.get("derived"):
        return f"{p['p_min_kw']:g} kW (derived, quantile {p['quantile']:g})"
    return f"{p['p_min_kw']:g} kW (given)"


def _search_text(entry: dict) -> str:
    c = entry["configuration"]
    res = sorted(set(c["resolution_pct"].values()))
    return f"{c['scan_step_pct']:g} / {', '.join(f'{x:g}' for x in res)}"


def table1_lines(r: dict) -> list[str]:
    """Table I of the headline configuration, then Table I per PV model and per flexible energy."""
    paper = r["paper"]
    hc, kwp = r["hosting_capacity_pct"], r["kwp_per_household"]
    head_model, limit = r["pv_minute_model"], r["curtailment_limit_pct"]
    head = r["sensitivity"]["pv_minute_model"][head_model]
    at = {
        c: r["dr_at_hosting_capacity"][c]["at"] for c in ("dr", "dr_voltage_only", "dr_without_curtailment")
    }
    criterion = {
        "dachcz": "zero load, every PV at rated power: 3 % rise at the worst node",
        "load_correlation": "no minute over 3 % (no-DR heater schedule, guard off)",
        "dr": f"no minute over 3 % and PV shed <= {limit:g} % of the available PV (EnWG §11 (2))",
        "dr_voltage_only": "no minute over 3 %, shed unbounded (the paper's wording)",
        "dr_without_curtailment": "no minute over 3 % and nothing shed",
    }
    paper_hc = {**paper["hosting_capacity_pct"], "dr_voltage_only": paper["hosting_capacity_pct"]["dr"]}
    paper_kwp = {**paper["kwp_per_household"], "dr_voltage_only": paper["kwp_per_household"]["dr"]}
    lines = [
        "## Table I: PV hosting capacity",
        "",
        f"PV minute model **{head_model}** (headline), flexible energy "
        f"{r['flexible_energy_kwh_per_day']:g} kWh/day, p_min = {_p_min_text(head['p_min_kw'])}. Load "
        f"correlation: actual load and PV, EWHs on the no-DR (spot-only) schedule, {GUARD_OFF}. DR: closed "
        f"loop, perfect forecast, {GUARD_ON}.",
        "",
        "| method | criterion | pvdr [%] | paper [%] | pvdr [kWp/household] | paper [kWp/household] | PV "
        "shed there [% of available] | PV shed there [kWh] |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for key in ("dachcz", "load_correlation", "dr", "dr_voltage_only", "dr_without_curtailment"):
        pc = _fmt(paper_hc.get(key), none="-")
        pk = _fmt(paper_kwp.get(key), ".3f", none="-")
        if key in ("dr", "dr_voltage_only"):
            pc, pk = f"{pc} (a)", f"{pk} (a)"
        shed_pct, shed_kwh = _shed_at(at[key]) if key in at else ("-", "-")
        lines.append(
            f"| {HC_NAMES[key]} | {criterion[key]} | {hc[key]:.2f} | {pc} | {kwp[key]:.3f} | {pk} | "
            f"{shed_pct} | {shed_kwh} |"
        )
    lines += [
        "",
        "(a) The paper gives one DR number, under its own wording: no node over the 3 % rise, shedding "
        '"in extreme situations also some PV generation", i.e. our voltage-only criterion; the headline DR '
        f"number adds the planning rule that at most {limit:g} % of the year's available PV may be shed "
        '(planned + guard; EnWG §11 (2) "Spitzenkappung").',
        "",
    ]
    sens = r["sensitivity"]
    cols = (
        "| {first} | p_min | DACHCZ [%] | load correlation [%] | DR [%] | DR, voltage only [%] | DR "
        "without curtailment [%] | PV shed at DR [% of available / kWh] | DR search step / resolution "
        "[points] |"
    )
    sep = "|---|---|---:|---:|---:|---:|---:|---:|---|"

    def row(label: str, e: dict) -> str:
        h = e["hosting_capacity_pct"]
        return (
            f"| {label} | {_p_min_text(e['p_min_kw'])} | {h['dachcz']:.2f} | {h['load_correlation']:.2f} | "
            f"{h['dr']:.2f} | {h['dr_voltage_only']:.2f} | {h['dr_without_curtailment']:.2f} | "
            f"{e['dr_shed_pct_at_hosting_capacity']:.2f} / {e['dr_shed_kwh_at_hosting_capacity']:.1f} | "
            f"{_search_text(e)} |"
        )

    ph = paper["hosting_capacity_pct"]
    paper_row = (
        f"| paper | - | {ph['dachcz']:.2f} | {ph['load_correlation']:.2f} | - | {ph['dr']:.2f} | - | - | - |"
    )
    lines += [
        "### Table I under each PV minute model",
        "",
        "How the 15-minute PV is spread to minutes and buses: `wvm` gives every bus its own minute series "
        "with the geographic smoothing of the wavelet variability model, `point_sensor` copies one "
        "point-sensor minute series to every bus, `interpolated` has no minute variability. Each model "
        "has its own derived p_min; the other models' DR searches are coarser (step / resolution in the "
        "last column). Same flexible energy, guards and criteria as above.",
        "",
        cols.format(first="PV minute model"),
        sep,
    ]
    for model, e in sens["pv_minute_model"].items():
        lines.append(row(f"{model}" + (" (headline)" if model == head_model else ""), e))
    if len(sens["pv_minute_model"]) == 1:
        lines.append("| (other models not run: `--no-sensitivity`) | | | | | | | | |")
    lines += [paper_row, ""]
    hf = _head_flex(r)
    lines += [
        "### Table I with other flexible energy (headline PV model): a sensitivity",
        "",
        "The heaters' flexibility is their daily hot-water energy, feeder total: ours "
        f"{r['flexible_energy_kwh_per_day']:g} kWh/day ({r['data']['households_with_ewh']} households x "
        f"{head['ewh_demand_kwh_per_household_day']:.3g} kWh); the paper states "
        f"{paper['flexible_energy_kwh_per_day']:g} kWh/day (20 x 4.5 kW x 4 h). A value sets the hot-water "
        "demand per household (value / households served by heaters) and with it the tanks (24 h of the "
        "demand). Penetration is relative to the consumption, which includes the heaters, so the DACHCZ "
        "capacity moves in % (not in kWp). This is a sensitivity, not our data's answer.",
        "",
        cols.format(first="flexible energy [kWh/day]"),
        sep,
    ]
    for key, e in sens["flexible_energy_kwh_per_day"].items():
        lines.append(row(f"{key}" + (" (headline)" if key == hf else ""), e))
    if len(sens["flexible_energy_kwh_per_day"]) == 1:
        lines.append("| (no other value run) | | | | | | | | |")
    lines.append("")
    return lines


def _outcomes(row: dict) -> str:
    p = row["passed"]
    return f"{_ok(p['dr'])} | {_ok(p['dr_voltage_only'])} | {_ok(p['dr_without_curtailment'])}"


def _criteria_text(search: dict) -> str:
    bits = []
    for name, c in search["criteria"].items():
        hi = "none (capped)" if c["hi_pct"] is None else f"{c['hi_pct']:.2f} %"
        nm = (
            "; **non-monotone**: passes above it at "
            f"{', '.join(f'{p:.2f}' for p in c['passes_above_failure_pct'])} %"
            if c["non_monotone"]
            else ""
        )
        bits.append(f"{HC_NAMES[name]} {c['value_pct']:.2f} % (lowest failure {hi}{nm})")
    return "; ".join(bits)


def search_lines(r: dict) -> list[str]:
    """How the searches ran, every evaluated point with its outcomes, the non-monotone flags."""
    st = r["settings"]
    var = st["variant"]
    srch = r["hosting_search"]
    lc, dr = srch["load_correlation"], srch["dr"]
    lines = [
        "## Hosting-capacity searches",
        "",
        f"- Load correlation: k-section with {st['search_points_per_round']} penetration(s) per round to "
        f"{var['resolution_pct']:g} points, from 0 to {var['search_hi_pct']:g} %. Its outcome is "
        "physically monotone (no control; the heaters' no-DR schedule does not depend on PV, so more PV "
        "raises every node's voltage in every minute), so the search assumes it; it still checks: "
        f"non-monotone **{'yes' if lc['non_monotone'] else 'no'}**. Bracket [{lc['lo_pct']:.2f}, "
        f"{_fmt(lc['hi_pct'])}] % in {lc['rounds']} rounds.",
        f"- DR: no monotonicity assumed. A scan from the DACHCZ capacity ({dr['start_pct']:.2f} %) in "
        f"steps of {dr['scan_step_pct']:g} points (on multiples of the step) to {var['scan_margin_steps']} "
        "step(s) past the highest first failure of the three criteria (past the margin beyond the "
        "headline criterion's first failure the step doubles from point to point while another criterion "
        "still passes), then k-section refinement of each criterion's bracket (DR to "
        f"{dr['resolution_pct']['dr']:g} points, voltage only and without curtailment to "
        f"{dr['resolution_pct']['dr_voltage_only']:g}); every point is judged on every criterion (the same "
        "closed-loop run gives the minutes over 3 % and the shed). Reported: the highest passing point "
        "below the lowest failing one. A criterion failing at the start steps down by the scan step (zero "
        f"PV passes). Headline: {dr['points']} points in {dr['rounds']} rounds ({dr['scan_rounds']} scan "
        f"rounds); non-monotone **{'yes' if dr['non_monotone'] else 'no'}**. {_criteria_text(dr)}.",
        "- Sensitivity configurations: the scan starts at the first multiple of its step "
        f"({var['sensitivity_scan_step_pct']:g} points) at or above the DACHCZ capacity, resolution "
        f"{var['sensitivity_resolution_pct']:g} points, margin {var['sensitivity_margin_steps']} step(s) "
        "(coarser, to keep the full run within its time budget).",
        "",
        f"### DR search ({r['pv_minute_model']}, headline): every evaluated point",
        "",
        "| penetration [%] | minutes over 3 % | highest rise [p.u.] | PV shed [kWh] | [% of available] | "
        "planned shed [kWh] | guard shed [kWh] | guard heater energy [kWh] | DR | voltage only | without "
        "curtailment |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---|",
    ]
    for row in dr["runs"]:
        lines.append(
            f"| {row['penetration_pct']:.2f} | {row['violation_minutes']} | "
            f"{row['max_voltage_rise_pu']:.4f} | {row['energy_shed_kwh']:.1f} | "
            f"{row['shed_pct_of_available']:.2f} | {row['energy_shed_planned_kwh']:.1f} | "
            f"{row['energy_shed_realtime_kwh']:.1f} | {row['guard_heater_energy_kwh']:.1f} | "
            f"{_outcomes(row)} |"
        )
    pts = ", ".join(
        f"{row['penetration_pct']:.2f} ({'pass' if row['passed'] else 'fail'}, {row['violation_minutes']} "
        "min)"
        for row in lc["runs"]
    )
    lines += ["", f"Load correlation ({r['pv_minute_model']}, headline), every evaluated point: {pts}.", ""]
    others = [(label, e) for label, e in _sensitivity_entries(r) if not e["configuration"]["headline"]]
    for label, e in others:
        s = e["hosting_search"]["dr"]
        lines += [
            f"### DR search, sensitivity {label}",
            "",
            f"{s['points']} points in {s['rounds']} rounds; non-monotone "
            f"**{'yes' if s['non_monotone'] else 'no'}**. {_criteria_text(s)}. Load correlation "
            "non-monotone: "
            f"**{'yes' if e['hosting_search']['load_correlation']['non_monotone'] else 'no'}**.",
            "",
            "| penetration [%] | minutes over 3 % | PV shed [% of available] | guard shed [kWh] | guard "
            "heater energy [kWh] | DR | voltage only | without curtailment |",
            "|---:|---:|---:|---:|---:|---|---|---|",
        ]
        for row in s["runs"]:
            lines.append(
                f"| {row['penetration_pct']:.2f} | {row['violation_minutes']} | "
                f"{row['shed_pct_of_available']:.2f} | {row['energy_shed_realtime_kwh']:.1f} | "
                f"{row['guard_heater_energy_kwh']:.1f} | {_outcomes(row)} |"
            )
        lines.append("")
    return lines


def _sensitivity_entries(r: dict) -> list[tuple[str, dict]]:
    """Every configuration once: (label, Table I entry), the headline first."""
    out: dict[str, tuple[str, dict]] = {}
    for model, e in r["sensitivity"]["pv_minute_model"].items():
        out.setdefault(e["configuration"]["name"], (model, e))
    for key, e in r["sensitivity"]["flexible_energy_kwh_per_day"].items():
        out.setdefault(e["configuration"]["name"], (f"{e['pv_minute_model']}, {key} kWh/day", e))
    return sorted(out.values(), key=lambda le: not le[1]["configuration"]["headline"])


def _days(row: dict, n: int = 3) -> str:
    days = sorted(row.get("days_with_violations", []), key=lambda d: -int(d["minutes"]))[:n]
    return ", ".join(f"{d['date']} ({d['minutes']} min)" for d in days) or "none"


def _shed_days(row: dict, n: int = 3) -> str:
    days = list(row.get("top_shed_days", []))[:n]
    return (
        ", ".join(
            f"{d['date']} ({d['shed_kwh']:.1f} kWh shed, guard heaters {d['guard_heater_kwh']:.1f} kWh)"
            for d in days
        )
        or "none"
    )


def _why_fails(row: dict, limit: float, crit: str) -> str:
    """What fails ``crit`` at ``row``: minutes over 3 % (with the worst days) and the shed it allows."""
    reasons = []
    if row["violation_minutes"] > 0:
        reasons.append(
            f"{row['violation_minutes']} minutes over 3 % on {len(row.get('days_with_violations', []))} "
            f"day(s) (most: {_days(row)})"
        )
    if crit == "dr" and row["shed_pct_of_available"] > limit and row["energy_shed_kwh"] > 1e-6:
        reasons.append(f"shed {row['shed_pct_of_available']:.2f} % of the available PV (limit {limit:g} %)")
    if crit == "dr_without_curtailment" and row["energy_shed_kwh"] > 1e-6:
        reasons.append(f"shed {row['energy_shed_kwh']:.3g} kWh")
    return " and ".join(reasons) or "nothing (passes)"


def dr_findings(r: dict) -> list[str]:
    """Where DR's gain over load correlation comes from and what limits it, from the numbers (pure)."""
    hc = r["hosting_capacity_pct"]
    limit = r["curtailment_limit_pct"]
    paper = r["paper"]["hosting_capacity_pct"]
    gain = hc["dr"] - hc["load_correlation"]
    paper_gain = paper["dr"] - paper["load_correlation"]
    holds = gain >= WELL_ABOVE_POINTS
    out = [
        (
            f"DR raises the hosting capacity {gain:+.2f} points over load correlation ({hc['dr']:.2f} vs "
            f"{hc['load_correlation']:.2f} %; voltage only "
            f"{hc['dr_voltage_only'] - hc['load_correlation']:+.2f}, without curtailment "
            f"{hc['dr_without_curtailment'] - hc['load_correlation']:+.2f}); the paper: {paper_gain:+.2f} "
            f"({paper['dr']:.2f} vs {paper['load_correlation']:.2f} %). The paper's claim that DR raises "
            f"the hosting capacity well above load correlation (here: by at least {WELL_ABOVE_POINTS:g} "
            "points) " + ("**holds** on our data." if holds else "**does not hold** on our data.")
        )
    ]
    others = []
    for label, e in _sensitivity_entries(r):
        if e["configuration"]["headline"]:
            continue
        h = e["hosting_capacity_pct"]
        others.append(
            f"{label}: {h['dr'] - h['load_correlation']:+.2f} ({h['dr']:.2f} vs "
            f"{h['load_correlation']:.2f} %)"
        )
    if others:
        out.append("The same gain in the sensitivities (coarser DR search): " + "; ".join(others) + ".")
    pts = r["dr_at_hosting_capacity"]
    if abs(hc["dr"] - hc["dr_voltage_only"]) < 1e-9:
        out.append(
            f"The 3 % rise binds before the {limit:g} % curtailment limit: the headline and the "
            "voltage-only DR numbers coincide."
        )
    elif hc["dr"] < hc["dr_voltage_only"]:
        out.append(
            f"The curtailment limit binds: voltage alone would allow {hc['dr_voltage_only']:.2f} %, but "
            f"above {hc['dr']:.2f} % the year sheds more than {limit:g} % of its available PV."
        )
    else:
        out.append(
            f"The headline DR number ({hc['dr']:.2f} %) lies above the voltage-only one "
            f"({hc['dr_voltage_only']:.2f} %): the outcomes are not monotone (see the search)."
        )
    for crit in ("dr", "dr_voltage_only"):
        at, fail = pts[crit]["at"], pts[crit]["first_failure_above"]
        name = {"dr": "DR", "dr_voltage_only": "voltage-only DR"}[crit]
        if at is not None:
            out.append(
                f"At the {name} hosting capacity ({at['penetration_pct']:.2f} %) the guard switched "
                f"heaters on for {at['guard_heater_minutes']} heater-minutes "
                f"({at['guard_heater_energy_kwh']:.1f} kWh); PV shed {at['energy_shed_kwh']:.1f} kWh = "
                f"{at['shed_pct_of_available']:.2f} % of the available {at['pv_energy_kwh']:.0f} kWh "
                f"({_split(at)}); {at['violation_minutes']} minutes over 3 %. Days shedding most: "
                f"{_shed_days(at)}."
            )
        if fail is not None:
            out.append(
                f"The first failing point above it ({fail['penetration_pct']:.2f} %) fails on "
                f"{_why_fails(fail, limit, crit)}; PV shed {fail['energy_shed_kwh']:.1f} kWh "
                f"({_split(fail)}). Days shedding most: {_shed_days(fail)}."
            )
        elif at is not None:
            out.append(
                f"The {name} search never failed up to {r['settings']['variant']['search_hi_pct']:g} % "
                "(capped)."
            )
    lc_runs = r["hosting_search"]["load_correlation"]["runs"]
    lc_fail = [x for x in lc_runs if not x["passed"]]
    dr_runs = r["hosting_search"]["dr"]["runs"]
    if lc_fail and dr_runs:
        f0 = min(lc_fail, key=lambda x: x["penetration_pct"])
        near = min(dr_runs, key=lambda x: abs(x["penetration_pct"] - f0["penetration_pct"]))
        out.append(
            f"Where load correlation first fails ({f0['penetration_pct']:.2f} %: {f0['violation_minutes']} "
            "minutes over 3 % with the no-DR schedule), the DR run nearest to it "
            f"({near['penetration_pct']:.2f} %) has {near['violation_minutes']} minutes over 3 %. DR acts "
            "there through the controller's heater schedule and shed (planned against p_min) and the "
            f"guard's heater switching and shed: {_split(near)}; {near['shed_pct_of_available']:.2f} % of "
            "the available PV shed."
        )
    return out


def grouping_explanations(rows: list[dict]) -> list[str]:
    """One sentence per grouping row that sheds less than a finer control, attributed with the split (pure).

    Each row is compared with the next finer one and with the finest (individual control). The total
    shed is the controller's planned shed plus the guard's real-time shed; the sentence says which of
    the two made the difference, and how the heater energy the guard switched on changed.
    """
    out = []
    for kind in ("ewh", "pv"):
        part = sorted((x for x in rows if x["grouped"] == kind), key=lambda x: -x["n_groups"])
        for i, row in enumerate(part):
            finer = part[:i]
            if not finer:
                continue
            refs = {id(x): x for x in (finer[-1], finer[0])}.values()  # the next finer and the finest
            for ref in refs:
                d_total = row["energy_shed_kwh"] - ref["energy_shed_kwh"]
                if d_total >= -_BEATS_KWH:
                    continue
                d_plan = row["energy_shed_planned_kwh"] - ref["energy_shed_planned_kwh"]
                d_guard = row["energy_shed_realtime_kwh"] - ref["energy_shed_realtime_kwh"]
                d_heat = row["guard_heater_energy_kwh"] - ref["guard_heater_energy_kwh"]
                if d_guard <= 0.5 * d_total:
                    why = (
                        "mostly the guard's real-time shed: the minute-level plant, not the plan, makes "
                        f"the difference (the guard's heater energy {d_heat:+.1f} kWh)"
                    )
                elif kind == "ewh":
                    why = (
                        "mostly the planned shed: an EWH group is planned on its members' summed power "
                        "and summed SoC, so grouping removes switching choices but loosens the tank "
                        "limits (the plan can count on a member whose tank is full), and the days start "
                        "from other tank states; the guard makes up part of it in real time"
                    )
                else:
                    why = (
                        "mostly the planned shed: the plans start from other tank states (the previous "
                        "days' guard switching differs) and are optimal only to the MIP gap"
                    )
                cost = row["total_cost_eur"] - ref["total_cost_eur"]
                out.append(
                    f"{kind.upper()}, {row['n_groups']} group(s) shed {-d_total:.1f} kWh less than "
                    f"{ref['n_groups']} ({row['energy_shed_kwh']:.1f} vs {ref['energy_shed_kwh']:.1f} kWh; "
                    f"cost {cost:+.2f} EUR): planned shed {d_plan:+.1f} kWh, guard shed {d_guard:+.1f} "
                    f"kWh, guard heater energy {d_heat:+.1f} kWh; {why}."
                )
    return out


def _findings(r: dict) -> list[str]:
    """Plain statements on the paper's other qualitative findings, decided from our numbers."""
    hc = r["hosting_capacity_pct"]
    out = []
    if hc["dr"] > hc["dachcz"]:
        out.append(
            f"DR raises the hosting capacity above DACHCZ by {hc['dr'] - hc['dachcz']:.1f} points (paper: "
            "24.2)."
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
            f"**Does not hold:** losses at {top:.0f} % ({loss[top]:.2f} %) are well above the no-PV level "
            f"({l0:.2f} %)."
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
            f"{_fmt(pv['total_cost_increase_pct'], '.1f')} %: PV grouping raises shed much faster than "
            "cost " + ("(holds)." if pv_fast else "(**does not hold**).")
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
        cmd = [row for row in sw if (row.get("switches_commanded_per_ewh_per_day") or 99.0) < 4.0]
        out.append(
            "**Does not hold:** no penalty of the sweep brings switching, the guard's switchings included, "
            "under 4 per EWH and day"
            + (
                f" (the controller's commands alone are under 4 from c_sw = "
                f"{min(row['c_sw_eur'] for row in cmd):g} EUR)."
                if cmd
                else "."
            )
        )
    mpc, da = r["mpc_vs_perfect"], r["day_ahead_vs_perfect"]
    if None not in (mpc["energy_shed_increase_pct"], da["energy_shed_increase_pct"]):
        holds = da["energy_shed_increase_pct"] > mpc["energy_shed_increase_pct"]
        if holds and da["energy_shed_increase_pct"] - mpc["energy_shed_increase_pct"] < 5:
            out.append(
                "Hourly MPC sheds only slightly less than the day-ahead schedule "
                f"({mpc['energy_shed_increase_pct']:.1f} % vs {da['energy_shed_increase_pct']:.1f} %; "
                "paper 4.17 % vs 29.61 %): the paper's large gap **does not hold** here."
            )
            return out
        out.append(
            "Hourly MPC sheds less than the day-ahead schedule "
            + ("(holds)." if holds else "(**does not hold**).")
        )
    return out


MODE_NAMES = {
    "transformer": "transformer (the paper's)",
    "feeder_heads": "feeder_heads",
    "voltage": "voltage",
}


def controller_mode_lines(r: dict) -> list[str]:
    """Table I per controller mode (headline PV model and flexible energy), with the shed at 70 % and the
    voltage safety 5 points above each mode's DR hosting capacity."""
    modes = r.get("controller_modes") or {}
    if not modes:
        return []
    best = r["best_controller_mode"]
    lc = r["hosting_capacity_pct"]["load_correlation"]
    paper_hc = r["paper"]["hosting_capacity_pct"]
    lines = [
        "### Table I per controller mode",
        "",
        'What the controller sees of the feeder (docs/controller.md, "Controller modes"): `transformer` '
        "plans eq. (1) at the transformer with the derived p_min and its guard watches the transformer "
        "power; `feeder_heads` plans eq. (1) per outgoing feeder with each head's limit derived the same "
        "way, its guard watches each head; `voltage` plans the linearised voltage rise of every bus, its "
        "guard watches the bus voltages. In the feeder-aware modes the transformer's own limit is its "
        "rating. Headline PV model and flexible energy, perfect forecast; load correlation does not depend "
        "on the controller. The DR searches of the feeder-aware modes are coarser (step / resolution in "
        "the last column).",
        "",
        "| controller mode | limits | DR [%] | DR - load correlation [points] | DR, voltage only [%] | DR "
        "without curtailment [%] | PV shed at DR [% / kWh] | PV shed at 70 % [kWh / % of available] | "
        "minutes over 3 % at DR + 5 points | DR search step / resolution [points] |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for mode, e in modes.items():
        h = e["hosting_capacity_pct"]
        lim = e["p_min_kw"].get("controller_mode_limits") or {"p_min_kw": e["p_min_kw"]["p_min_kw"]}
        lim_txt = ", ".join(
            f"{k} {v:g}" if not isinstance(v, list | tuple) else f"{k} {'/'.join(f'{x:g}' for x in v)}"
            for k, v in lim.items()
        )
        name = MODE_NAMES.get(mode, mode) + (" **best**" if mode == best else "")
        over = e["minutes_over_limit_5_points_above_hosting_capacity"]
        lines.append(
            f"| {name} | {lim_txt} kW | {h['dr']:.2f} | {h['dr'] - lc:+.2f} | {h['dr_voltage_only']:.2f} | "
            f"{h['dr_without_curtailment']:.2f} | {e['dr_shed_pct_at_hosting_capacity']:.2f} / "
            f"{e['dr_shed_kwh_at_hosting_capacity']:.1f} | {e['energy_shed_kwh_at_70_pct']:.1f} / "
            f"{e['energy_shed_pct_at_70_pct']:.2f} | {over} (at {e['probe_penetration_pct']:.1f} %) | "
            f"{_search_text(e)} |"
        )
    lines += [
        "",
        f"Best mode by DR hosting capacity: **{best}**, "
        f"{modes[best]['hosting_capacity_pct']['dr'] - lc:+.2f} points over load correlation (the paper: "
        f"{paper_hc['dr'] - paper_hc['load_correlation']:+.2f}).",
        "",
    ]
    return lines


def best_mode_study_lines(r: dict) -> list[str]:
    """Grouping, switching penalty and Table II at 70 % in the best controller mode beside the paper's mode
    (pure); empty when the best mode is the paper's or its studies were not run."""
    b = r.get("best_controller_mode_studies") or {}
    if b.get("status") == "not_run":
        return [
            f"The grouping, switching-penalty and Table II runs of the best mode ({b['controller_mode']}) "
            "were not run in this variant (`pvdr reproduce --best-mode-studies` adds them).",
            "",
        ]
    if b.get("status") != "run":
        return []
    m = b["controller_mode"]
    lines = [
        f"### Grouping, switching penalty and Table II in the best mode ({m}) beside the paper's mode",
        "",
        "Both at 70 % penetration, perfect forecast unless stated, the same days; PV shed [kWh] and total "
        "cost [EUR].",
        "",
        f"| grouped | groups | shed, transformer | shed, {m} | cost, transformer | cost, {m} |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    head = {(row["grouped"], row["n_groups"]): row for row in r["grouping"]}
    for row in b["grouping"]:
        h = head.get((row["grouped"], row["n_groups"]))
        if h is None:
            continue
        lines.append(
            f"| {row['grouped'].upper()} | {row['n_groups']} | {h['energy_shed_kwh']:.1f} | "
            f"{row['energy_shed_kwh']:.1f} | {h['total_cost_eur']:.2f} | {row['total_cost_eur']:.2f} |"
        )
    lines += [
        "",
        f"| c_sw [EUR] | switches per EWH per day, transformer | {m} | shed, transformer | shed, {m} | "
        f"cost, transformer | cost, {m} |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    head_sw = {row["c_sw_eur"]: row for row in r["switching_penalty"]}
    for row in b["switching_penalty"]:
        h = head_sw.get(row["c_sw_eur"])
        if h is None:
            continue
        lines.append(
            f"| {row['c_sw_eur']:g} | {h['switches_per_ewh_per_day']:.2f} | "
            f"{row['switches_per_ewh_per_day']:.2f} | {h['energy_shed_kwh']:.1f} | "
            f"{row['energy_shed_kwh']:.1f} | {h['total_cost_eur']:.2f} | {row['total_cost_eur']:.2f} |"
        )
    paper = r["paper"]
    lines += [
        "",
        f"| Table II at 70 % | shed increase, transformer [%] | {m} [%] | paper [%] | cost increase, "
        f"transformer [%] | {m} [%] | paper [%] |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for key, label in (("mpc_vs_perfect", "MPC"), ("day_ahead_vs_perfect", "Day-ahead")):
        h70 = r[key]["per_penetration"][0][key.split("_vs_")[0]]
        t = b[key]
        lines.append(
            f"| {label} | {_fmt(h70['energy_shed_increase_pct'])} | {_fmt(t['energy_shed_increase_pct'])} | "
            f"{paper[key]['energy_shed_increase_pct']:.2f} | {_fmt(h70['total_cost_increase_pct'])} | "
            f"{_fmt(t['total_cost_increase_pct'])} | {paper[key]['total_cost_increase_pct']:.2f} |"
        )
    return [*lines, ""]


def uncertainty_section(r: dict, paper: dict) -> list[str]:
    """Table II per uncertainty mode and hot-water demand (``forecast_uncertainty``), or one line saying
    it was not run."""
    fu = r.get("forecast_uncertainty", {})
    head = ["### Table II per uncertainty mode", ""]
    if "penetration_pct" not in fu:
        return [*head, "Not run (`pvdr reproduce --forecast-uncertainty` adds it).", ""]
    seeds = fu["mpc"]["70"]["known"]["seeds"]
    lines = [
        *head,
        f"{fu['days_simulated']} days (blocks {fu['blocks']}), {len(seeds)} forecast-error seeds {seeds}; "
        "mean (standard deviation) over the seeds of the increase over the perfect-forecast run of the same "
        "seed and demand. Known demand: the controller is told the true draws; learned: each heater's "
        "metered delivery of the last 7 days. Comfort overrides: heater-minutes switched on by the "
        "thermostat's comfort floor.",
        "",
        "| penetration | mode | demand | shed increase [%] | cost increase [%] | comfort overrides [min] | "
        "switches per EWH per day | unmet hot water [kWh] | solve per request [s] |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for key, pct in fu["penetration_pct"].items():
        for mode, (label, _) in UNCERTAINTY_LABELS.items():
            if mode not in fu:
                continue
            for demand in ("known", "learned"):
                e = fu[mode][key][demand]
                sh, co = e["energy_shed_increase_pct"], e["total_cost_increase_pct"]
                lines.append(
                    f"| {pct:.2f} % | {label} | {demand} | {_fmt(sh['mean'])} ({_fmt(sh['std'])}) | "
                    f"{_fmt(co['mean'])} ({_fmt(co['std'])}) | {e['comfort_override_minutes']:.0f} | "
                    f"{e['switches_per_ewh_per_day']:.2f} | {e['unmet_hot_water_kwh']:.2f} | "
                    f"{e['solve_seconds_per_request']:.3f} |"
                )
    p = paper["mpc_vs_perfect"]
    lines.append("")
    if "mpc_realtime_shed" in fu:
        lines += [
            "The uncertainty-aware modes leave the PV shed to the plant's real-time guard (the recourse "
            "their plans assume); deterministic MPC and day-ahead command the shed of their plan, as the "
            "paper's controller does. *MPC, real-time shed* is deterministic MPC with the guard's shed (the "
            "gain of the shed alone) and *perfect, real-time shed* the perfect-forecast plan with it (the "
            "reference of the same shed).",
            "",
        ]
    lines += [
        f"Paper (MPC, 70 %): shed +{p['energy_shed_increase_pct']:.2f} %, "
        f"cost +{p['total_cost_increase_pct']:.2f} %.",
        "",
    ]
    for demand, t in fu.get("target_70", {}).items():
        mpc = (
            f"MPC {_fmt(t['mpc_energy_shed_increase_pct'], '+.2f')} % / "
            f"{_fmt(t['mpc_total_cost_increase_pct'], '+.2f')} %"
        )
        if t["best_mode"] is None:
            lines.append(
                f"- Target at 70 %, {demand} demand: **missed**, no uncertainty-aware mode costs no "
                f"more than MPC ({mpc})."
            )
            continue
        label = UNCERTAINTY_LABELS[t["best_mode"]][0]
        lines.append(
            f"- Target at 70 %, {demand} demand (at most half of MPC's shed increase at no higher cost "
            f"increase): **{'met' if t['met'] else 'missed'}**, {label} "
            f"{_fmt(t['best_energy_shed_increase_pct'], '+.2f')} % / "
            f"{_fmt(t['best_total_cost_increase_pct'], '+.2f')} % against {mpc} (shed / cost increase)."
        )
        same = t.get("best_over_perfect_realtime_shed_pct")
        if same is not None:
            lines.append(
                f"  Over the perfect plan with the same real-time shed: {label} sheds "
                f"{_fmt(same, '+.2f')} %, deterministic MPC "
                f"{_fmt(t['mpc_realtime_shed_over_perfect_realtime_shed_pct'], '+.2f')} %."
            )
    if fu.get("target_70"):
        lines.append("")
    return lines


def _floating_point_line(path: dict[str, Any] | None) -> list[str]:
    """The report's line on the floating-point path of the run (none if the run did not record it)."""
    if not path:
        return []
    numpy = "numpy's AVX-512 loops" + (" on" if path.get("numpy_avx512") else " off")
    blas = f"OpenBLAS kernels {path.get('openblas_coretype') or 'chosen by the CPU'}"
    return [
        f"- floating-point path: {numpy}, {blas} (docs/decisions.md #26: the committed numbers were computed "
        "without AVX-512, and another path can move them)"
    ]


def write_report(results: dict, out: Path, figures: list[Path]) -> Path:
    """``report.md`` in ``out`` from ``results`` (figures already drawn)."""
    r, paper = results, results["paper"]
    v = r["variant"]
    st, data = r["settings"], r["data"]
    model = r["pv_minute_model"]
    used = f"PV minute model {model}, p_min = {st['p_min_kw']:g} kW, perfect forecast, {GUARD_ON}"
    lines = [
        f"# pvdr reproduction of Li, Borsche, Andersson: PV integration with demand response ({v} variant)",
        "",
    ]
    if v != "full":
        lines += [
            f"> **This is the {v} variant**, not the full reproduction: "
            f"{'; '.join(st['variant']['notes'])}. The sweeps simulate {st['days_simulated']} days per "
            f"run, the hosting-capacity searches {st['search_days_simulated']} and Table II "
            f"{st['forecast_days_simulated']} (penetrations are still annual: the kWp per household is set "
            "from the whole year's consumption and PV yield). Voltage-based hosting capacities found on a "
            "subset of days are upper bounds of the full-year ones (a day left out can only remove "
            "violations); the DR shed share of the available PV is that of the simulated days.",
            "",
        ]
    own = st.get("user_files")
    if own:
        names = ", ".join(f"{k} `{Path(v['path']).name}`" for k, v in own.items())
        lines += [f"> **Data: your own files** ({names}), not the embedded reference year.", ""]
    source = "your own files" if own else "an embedded 2015 reference year"
    lines += [
        "Our numbers differ from the paper's, and are not tuned toward them. The inputs differ: other "
        f"load, PV and price data ({source}), a reconstructed feeder (calibrated "
        "only to the paper's stated inputs: DACHCZ 3 % at 0.865 kWp per household, >= 0.96 p.u. at peak), "
        f"a substituted hot-water profile, and a passive peak of {data['passive_peak_kw']:.0f} kW instead "
        "of the paper's 220 kVA (the controller's p_max stays 220 kW as the paper states). Where a "
        "difference can be explained it is explained below; the findings sections say plainly which "
        "qualitative results hold.",
        "",
    ]
    lines += table1_lines(r)
    lines += controller_mode_lines(r)
    lines += best_mode_study_lines(r)
    lines += ["## Where DR's gain over load correlation comes from, and what limits it", ""]
    lines += [f"- {s}" for s in dr_findings(r)]
    lines += [""]
    lines += search_lines(r)
    lines += [
        "## Losses",
        "",
        f"Closed loop with DR at every point ({used}).",
        "",
        "| quantity | pvdr | paper |",
        "|---|---:|---:|",
        f"| losses at 0 % PV [% of energy delivered] | {r['losses_pct_at_zero_pv']:.2f} | "
        f"{paper['losses_pct_at_zero_pv']:.2f} |",
        f"| penetration of minimum losses [%] | {r['min_loss_penetration_pct']:.1f} | "
        f"{paper['min_loss_penetration_pct']:.1f} |",
        "| DR first sheds PV above [%] (highest loss-grid point without shed) | "
        f"{r['dr_sheds_above_pct']:.0f} | about {paper['dr_first_needed_above_pct']:.0f} (DR first needed) "
        "|",
        "",
        "| penetration [%] | losses [%] | PV shed [kWh] | [% of available] | planned shed [kWh] | guard "
        "shed [kWh] | guard heater energy [kWh] | minutes over 3 % |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {row['penetration_pct']:.0f} | {row['losses_pct']:.3f} | {row['energy_shed_kwh']:.1f} | "
        f"{row['shed_pct_of_available']:.2f} | {row['energy_shed_planned_kwh']:.1f} | "
        f"{row['energy_shed_realtime_kwh']:.1f} | {row['guard_heater_energy_kwh']:.1f} | "
        f"{row['violation_minutes']} |"
        for row in r["losses"]
    ]
    lines += [
        "",
        "Our losses at 0 % PV are lower than the paper's mainly because our passive peak is "
        f"{data['passive_peak_kw']:.0f} kW, not 220 kVA: losses grow with the square of the current.",
        "",
        "## Grouping at 70 % penetration",
        "",
        f"{used}. PV shed split into the controller's plan and the guard, and the heater energy the guard "
        "switched on.",
        "",
        "| grouped | groups | PV control | shed [kWh] | planned [kWh] | guard shed [kWh] | guard heater "
        "energy [kWh] | total cost [EUR] | shed increase [%] | cost increase [%] |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {row['grouped'].upper()} | {row['n_groups']} | {row['pv_control']} | "
        f"{row['energy_shed_kwh']:.1f} | {row['energy_shed_planned_kwh']:.1f} | "
        f"{row['energy_shed_realtime_kwh']:.1f} | {row['guard_heater_energy_kwh']:.1f} | "
        f"{row['total_cost_eur']:.2f} | {_fmt(row['energy_shed_increase_pct'], '.1f')} | "
        f"{_fmt(row['total_cost_increase_pct'], '.2f')} |"
        for row in r["grouping"]
    ]
    expl = grouping_explanations(r["grouping"])
    lines += [
        "",
        "The paper gives this study as figures only (EWH grouping: shed and cost rise at similar rates; "
        "PV grouping: shed rises much faster than cost).",
        "",
    ]
    if expl:
        lines += [
            "Rows where a coarser control sheds less than a finer one, attributed with the split columns "
            "(planned shed, guard shed, guard heater energy):",
            "",
            *[f"- {s}" for s in expl],
            "",
        ]
    else:
        lines += ["No coarser control sheds less than a finer one.", ""]
    lines += [
        "## Switching penalty at 70 % penetration",
        "",
        f"{used}. One heater's step (4.5 kW for 10 min) shed costs "
        f"{st['one_heater_step_shed_cost_eur']:.3f} EUR at c_shed = {st['c_shed_eur_per_kwh']} EUR/kWh.",
        "",
        "Switches per EWH per day count the changes of each heater's applied on/off state, the guard's "
        "switchings included (the paper's measure); the controller's commanded states alone are beside them.",
        "",
        "| c_sw [EUR] | switches per EWH per day | commanded alone | shed [kWh] | "
        "planned [kWh] | guard shed [kWh] | guard "
        "heater energy [kWh] | total cost [EUR] | shed increase [%] | cost increase [%] |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {row['c_sw_eur']:g} | {row['switches_per_ewh_per_day']:.2f} | "
        f"{_fmt(row.get('switches_commanded_per_ewh_per_day'))} | {row['energy_shed_kwh']:.1f} | "
        f"{row['energy_shed_planned_kwh']:.1f} | {row['energy_shed_realtime_kwh']:.1f} | "
        f"{row['guard_heater_energy_kwh']:.1f} | {row['total_cost_eur']:.2f} | "
        f"{_fmt(row['energy_shed_increase_pct'], '.1f')} | {_fmt(row['total_cost_increase_pct'], '.2f')} |"
        for row in r["switching_penalty"]
    ]
    lines += [
        "",
        f"No DR (heating at the cheapest spot prices, PV ignored; PV minute model {model}, guard on): "
        f"**{r['no_dr_switches_per_ewh_per_day']:.2f}** switches per EWH per day, guard included "
        f"({_fmt(r.get('no_dr_switches_commanded_per_ewh_per_day'))} commanded alone; paper: "
        f"{paper['no_dr_switches_per_ewh_per_day']}).",
        "",
        "## Table II: forecast inaccuracy",
        "",
        f"PV minute model {model}, p_min = {st['p_min_kw']:g} kW, {GUARD_ON}.",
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
            f"{paper[key]['energy_shed_increase_pct']:.2f} | {_fmt(t['total_cost_increase_pct'])} | "
            f"{paper[key]['total_cost_increase_pct']:.2f} |"
        )
    lines += [
        "",
        f"The values above are at {r['mpc_vs_perfect']['at_penetration_pct']:.0f} % penetration, mean over "
        f"{len(st['variant']['forecast_seeds'])} forecast-error seeds (at the DR hosting capacity: "
        f"{len(st['variant'].get('forecast_seeds_at_dr', st['variant']['forecast_seeds']))}). Per "
        "penetration (mean, standard deviation and range over the seeds):",
        "",
        "| penetration [%] | mode | shed increase [%] (std; min..max) | shed increase [kWh] | cost "
        "increase [%] (std; min..max) |",
        "|---:|---|---|---:|---|",
    ]
    for pp in r["mpc_vs_perfect"]["per_penetration"]:
        for mode in ("mpc", "day_ahead"):
            m = pp[mode]
            s, c = m["energy_shed_increase_spread"], m["total_cost_increase_spread"]
            lines.append(
                f"| {pp['penetration_pct']:.2f} | {mode} | {_fmt(s['mean'])} ({_fmt(s['std'])}; "
                f"{_fmt(s['min'])}..{_fmt(s['max'])}) | {m['energy_shed_increase_kwh']:.1f} | "
                f"{_fmt(c['mean'])} ({_fmt(c['std'])}; {_fmt(c['min'])}..{_fmt(c['max'])}) |"
            )
    lines += [
        "",
        "Mean shed over the seeds and its split:",
        "",
        "| penetration [%] | mode | shed [kWh] | planned [kWh] | guard shed [kWh] | guard heater energy "
        "[kWh] |",
        "|---:|---|---:|---:|---:|---:|",
    ]
    for pp in r["mpc_vs_perfect"]["per_penetration"]:
        for mode in ("perfect", "mpc", "day_ahead"):
            m = pp[mode]["mean"]
            lines.append(
                f"| {pp['penetration_pct']:.2f} | {mode} | {m['energy_shed_kwh']:.1f} | "
                f"{m['energy_shed_planned_kwh']:.1f} | {m['energy_shed_realtime_kwh']:.1f} | "
                f"{m['guard_heater_energy_kwh']:.1f} |"
            )
    lines += [
        "",
        "Where the perfect-forecast run sheds (almost) nothing, a relative increase of energy shed is "
        "undefined (n/a); the absolute increase in kWh is given.",
        "",
        *uncertainty_section(r, paper),
        "## Other findings of the paper on our data",
        "",
    ]
    lines += [f"- {s}" for s in _findings(r)]
    ans = r.get("controller_answers")
    if ans and ans["answers"]:
        src = ", ".join(f"{k} {v}" for k, v in sorted(ans["by_source"].items()))
        deadline = _fmt(r["settings"].get("deadline_s"), "g")
        nodes = r["settings"].get("solver_mip_max_nodes")
        if nodes is not None:
            incumbent = (
                f"`incumbent` is the best plan at the solver's work limit ({nodes:,} branch-and-bound nodes "
                f"per MIP run), the same on any machine; the answer deadline ({deadline} s) is a wall-clock "
                "backstop, so a fallback would mean a solve met it"
            )
        else:
            incumbent = (
                "`incumbent` is the best plan at the solver's wall-clock limit (set by the answer deadline, "
                f"{deadline} s), so those plans, and the numbers that depend on them, vary with the "
                "machine's speed and load"
            )
        lines += [
            "",
            "## Controller answers",
            "",
            f"Over {ans['runs']} closed-loop runs the controller gave {ans['answers']} plans: {src} "
            f"({100 * ans['optimal_share']:.2f} % proven optimal); {ans['runs_with_fallback']} run(s) used "
            f"the service's fallback at least once. {incumbent}; `previous_plan` and "
            "`safe_rule` are fallbacks, not optimisations. Table II's per-seed rows in results.json list "
            "each run's sources.",
        ]
    lines += ["", "## Figures", ""]
    for p in figures:
        caption = FIGURES.get(p.name, OPTIONAL_FIGURES.get(p.name, p.name))
        lines += [f"![{caption}]({p.name})", "", f"*{caption}*", ""]
    run = r["run"]
    p_mins = "; ".join(f"{m}: {_p_min_text(p)}" for m, p in r["p_min_kw"].items())
    lines += [
        "## Settings",
        "",
        f"- variant: **{v}**; days simulated per task: {st['days_simulated']} (blocks "
        f"{st['variant']['blocks']}); kept days in the data: {data['kept_days']}",
        f"- PV minute model (headline): **{model}**; p_min per model: {p_mins} (derived from "
        f"{st['backflow_days_simulated']} days with the no-DR heater schedule unless given); p_max_kw = "
        f"{st['p_max_kw']:g} kW",
        f"- curtailment limit of the headline DR criterion: **{st['curtailment_limit_pct']:g} %** of the "
        f"available PV energy; nothing shed = at most {st['zero_shed_kwh']:g} kWh",
        f"- flexible energy (headline): {r['flexible_energy_kwh_per_day']:g} kWh/day; sensitivities "
        f"{'on' if st['sensitivity'] else 'off'}",
        f"- c_shed = {st['c_shed_eur_per_kwh']} EUR/kWh, data seed {st['data_seed']}",
        f"- PV capacity factor {100 * data['pv_capacity_factor']:.2f} %, consumption "
        f"{data['consumption_kwh_per_household_year']:.0f} kWh per household and year",
        f"- loss grid {st['variant']['loss_penetrations_pct']} %, groups {st['variant']['n_groups']}, c_sw "
        f"{st['variant']['c_sw_eur']} EUR, forecast seeds {st['variant']['forecast_seeds']}",
        f"- engine: {run.get('engine', '?')} with {run.get('workers', '?')} worker(s); {run['tasks_run']} "
        f"tasks run, {run['tasks_cached']} from the cache; wall time {run['wall_seconds']:.0f} s; code "
        f"version `{str(run.get('code_version', ''))[:12]}`",
        *_floating_point_line(run.get("floating_point_path")),
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
