"""The task sets of the paper's figures and tables, the hosting-capacity criteria, and the rows of results.

Every function here is pure: ``*_tasks`` build :class:`~plant_sim.reproduce.scenarios.Task` lists,
``*_rows`` turn the matching results (same order) into the rows of ``results.json``, the ``*_passes``
functions and :func:`dr_criteria` judge one result. All closed-loop runs of the sweeps use the
deterministic perfect-forecast mode (paper V.A-V.C) unless stated.

``base`` (the settings every task of a configuration shares) holds scenario fields
(:data:`~plant_sim.reproduce.scenarios.SCENARIO_FIELDS`) and may hold the task fields ``pv_minute_model``
and ``data_seed``, which :func:`~plant_sim.reproduce.scenarios.make_task` takes by name.

Closed-loop results split the PV shed into the controller's plan (``energy_shed_planned_kwh``) and the
plant's real-time guard (``energy_shed_realtime_kwh``), and report the heater energy the guard switched on
(``guard_heater_energy_kwh``) before it sheds PV; the rows carry all three.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from plant_sim.reproduce.scenarios import STUDY_PENETRATION, Task, make_task

Blocks = tuple[tuple[int, int], ...]
Result = dict[str, Any]

#: Individual control: one group per unit (20 EWHs, 20 PV units on the reference feeder) [-].
INDIVIDUAL_GROUPS = 20


def increase_pct(value: float, reference: float) -> float | None:
    """``100 * (value - reference) / reference`` [%]; ``None`` when the reference is (near) zero."""
    if not math.isfinite(reference) or abs(reference) < 1e-9:
        return None
    return 100.0 * (float(value) - float(reference)) / float(reference)


#: Scenario fields at the value :class:`plant_sim.loop.closed_loop.Scenario` gives them by default: a
#: closed-loop task leaves them out, so the same run asked for by two sweeps (individual control at 70 % is
#: the grouping reference, the 20-group points, the c_sw = 0 point and a losses point) is one task and runs
#: once.
SCENARIO_DEFAULTS = {
    "n_ewh_groups": None,
    "n_pv_groups": None,
    "pv_control": "auto",
    "c_sw_eur": 0.0,
    "guard": True,
}


def loop(blocks: Blocks, base: dict[str, Any], **kw: Any) -> Task:
    """A closed-loop task on ``blocks`` with ``base`` settings overridden by ``kw`` (defaults left out)."""
    fields = {**base, **kw}
    for key, default in SCENARIO_DEFAULTS.items():
        if (
            key in fields
            and fields[key] == default
            and isinstance(fields[key], bool) == isinstance(default, bool)
        ):
            del fields[key]
    return make_task("loop", blocks, **fields)


# ------------------------------------------------------------------------------------------- hosting
def load_correlation_task(blocks: Blocks, base: dict[str, Any], penetration: float) -> Task:
    """Load correlation at ``penetration``: no-DR EWH schedule, guard off (violations counted). The
    backflow limit plays no part (no DR, no guard), so the task is the same whatever ``base`` holds of it."""
    kw = {k: v for k, v in base.items() if k not in ("mode", "p_min_kw")}
    return make_task(
        "load_correlation", blocks, **{**kw, "mode": "no_dr", "guard": False}, penetration=penetration
    )


def dr_task(blocks: Blocks, base: dict[str, Any], penetration: float) -> Task:
    """With DR at ``penetration``: closed loop, perfect forecast, guard on."""
    return loop(blocks, base, mode="perfect", guard=True, penetration=penetration)


#: Of a configuration's ``base``, what decides the backflow limit (the no-DR schedule and the PV).
_BACKFLOW_FIELDS = (
    "pv_minute_model",
    "data_seed",
    "seed",
    "ewh_demand_kwh_per_household_day",
    "ewh_p_rated_kw",
    "ewh_storage_h",
    "ewh_hot_water_season",
    "feeder",
    "data",
)


def backflow_limit_task(blocks: Blocks, base: dict[str, Any], p_min_quantile: float = 0.0) -> Task:
    """The backflow limit ``p_min_kw`` of a configuration, derived with the no-DR heater schedule.

    ``p_min_quantile`` is the share of violating minutes allowed above the limit [-] (0: every minute
    above it stayed within the 3 % rise; docs/decisions.md #5).
    """
    kw = {k: v for k, v in base.items() if k in _BACKFLOW_FIELDS}
    return make_task("backflow_limit", blocks, **kw, p_min_quantile=float(p_min_quantile))


#: The DR criteria, the headline first (docs/decisions.md #12): 3 % rise never exceeded and the year's shed
#: within the curtailment limit; the paper's wording (voltage only); "DR without curtailment" (nothing shed).
DR_CRITERIA = ("dr", "dr_voltage_only", "dr_without_curtailment")

#: PV shed counted as none (numerical floor of the closed loop's energy balance) [kWh].
ZERO_SHED_KWH = 1e-6


def load_correlation_passes(result: Result) -> bool:
    """No minute over the 3 % rise."""
    return int(result["violation_minutes"]) == 0


def shed_pct_of_available(result: Result) -> float:
    """PV shed (planned + guard) as a share of the available PV energy [%] (0 without PV)."""
    available = float(result.get("pv_energy_kwh", 0.0))
    return 100.0 * float(result["energy_shed_kwh"]) / available if available > 0 else 0.0


def dr_voltage_only_passes(result: Result) -> bool:
    """The paper's wording: no minute over the 3 % rise, whatever is shed."""
    return int(result["violation_minutes"]) == 0


def dr_without_curtailment_passes(result: Result) -> bool:
    """No minute over the 3 % rise and nothing shed (at most :data:`ZERO_SHED_KWH`)."""
    return dr_voltage_only_passes(result) and float(result["energy_shed_kwh"]) <= ZERO_SHED_KWH


def dr_passes(result: Result, curtailment_limit_pct: float = 3.0) -> bool:
    """No minute over the 3 % rise and the shed at most ``curtailment_limit_pct`` of the available PV.

    The limit is the German planning rule for peak curtailment (EnWG §11 (2): 3 % of the yearly energy).
    """
    return dr_voltage_only_passes(result) and (
        float(result["energy_shed_kwh"]) <= ZERO_SHED_KWH
        or shed_pct_of_available(result) <= curtailment_limit_pct
    )


def dr_criteria(result: Result, curtailment_limit_pct: float = 3.0) -> dict[str, bool]:
    """Every criterion of :data:`DR_CRITERIA` on one closed-loop result."""
    return {
        "dr": dr_passes(result, curtailment_limit_pct),
        "dr_voltage_only": dr_voltage_only_passes(result),
        "dr_without_curtailment": dr_without_curtailment_passes(result),
    }


def guard_split(result: Result) -> dict[str, float]:
    """The shed split (planned / guard) and the guard's heater energy of a closed-loop result [kWh]."""
    return {
        "energy_shed_planned_kwh": float(result["energy_shed_planned_kwh"]),
        "energy_shed_realtime_kwh": float(result["energy_shed_realtime_kwh"]),
        "guard_heater_energy_kwh": float(result["guard_heater_energy_kwh"]),
        "guard_heater_minutes": int(result["guard_heater_minutes"]),
    }


def dr_run_row(penetration: float, result: Result, curtailment_limit_pct: float) -> dict[str, Any]:
    """One evaluated point of a DR search: its outcome for every criterion and what made it."""
    return {
        "penetration_pct": 100.0 * float(penetration),
        "passed": dr_criteria(result, curtailment_limit_pct),
        "violation_minutes": int(result["violation_minutes"]),
        "max_voltage_rise_pu": float(result["max_voltage_rise_pu"]),
        "energy_shed_kwh": float(result["energy_shed_kwh"]),
        "shed_pct_of_available": shed_pct_of_available(result),
        "pv_energy_kwh": float(result["pv_energy_kwh"]),
        "min_transformer_power_kw": float(result.get("min_transformer_power_kw", float("nan"))),
        **guard_split(result),
        "days_with_violations": list(result.get("days_with_violations", [])),
        "top_shed_days": list(result.get("top_shed_days", [])),
    }


def load_correlation_run_row(penetration: float, result: Result) -> dict[str, Any]:
    """One evaluated point of a load-correlation search."""
    return {
        "penetration_pct": 100.0 * float(penetration),
        "passed": load_correlation_passes(result),
        "violation_minutes": int(result["violation_minutes"]),
        "max_voltage_rise_pu": float(result["max_voltage_rise_pu"]),
    }


# -------------------------------------------------------------------------------------------- losses
def losses_tasks(blocks: Blocks, base: dict[str, Any], penetrations_pct: Sequence[float]) -> list[Task]:
    """Closed loop with DR at every penetration of the losses figure (the DR search's task: shared runs)."""
    return [dr_task(blocks, base, p / 100.0) for p in penetrations_pct]


def losses_rows(penetrations_pct: Sequence[float], results: Sequence[Result]) -> list[dict[str, Any]]:
    return [
        {
            "penetration_pct": float(p),
            "losses_pct": float(r["losses_pct"]),
            "losses_kwh": float(r["losses_kwh"]),
            "energy_shed_kwh": float(r["energy_shed_kwh"]),
            "shed_pct_of_available": shed_pct_of_available(r),
            **guard_split(r),
            "violation_minutes": int(r["violation_minutes"]),
        }
        for p, r in zip(penetrations_pct, results, strict=True)
    ]


def min_loss_penetration_pct(rows: Sequence[dict[str, Any]]) -> float:
    """Penetration of minimum losses [%]: vertex of the parabola through the lowest point and its neighbours.

    Falls back to the lowest point itself at the ends of the grid or when the three points are not convex.
    """
    p = np.array([float(r["penetration_pct"]) for r in rows])
    y = np.array([float(r["losses_pct"]) for r in rows])
    order = np.argsort(p)
    p, y = p[order], y[order]
    i = int(np.argmin(y))
    if 0 < i < len(p) - 1:
        a, b, _ = np.polyfit(p[i - 1 : i + 2], y[i - 1 : i + 2], 2)
        if a > 0:
            return float(np.clip(-b / (2 * a), p[i - 1], p[i + 1]))
    return float(p[i])


# ------------------------------------------------------------------------------------------ grouping
def grouping_tasks(blocks: Blocks, base: dict[str, Any], n_groups: Sequence[int]) -> list[Task]:
    """At 70 %: EWH groups varied (PV individual), then PV groups varied (EWH individual). On the reference
    feeder :data:`INDIVIDUAL_GROUPS` groups are individual control (``None``), the same task as the
    reference run's."""

    def groups(g: int) -> int | None:
        return None if g == INDIVIDUAL_GROUPS and "feeder" not in base else g

    ewh = [
        loop(blocks, base, mode="perfect", penetration=STUDY_PENETRATION, n_ewh_groups=groups(g))
        for g in n_groups
    ]
    pv = [
        loop(blocks, base, mode="perfect", penetration=STUDY_PENETRATION, n_pv_groups=groups(g))
        for g in n_groups
    ]
    return ewh + pv + [reference_task(blocks, base)]


def reference_task(blocks: Blocks, base: dict[str, Any]) -> Task:
    """Individual control, no switching penalty, perfect forecast, 70 % (the sweeps' reference)."""
    return loop(blocks, base, mode="perfect", penetration=STUDY_PENETRATION)


def grouping_rows(n_groups: Sequence[int], results: Sequence[Result]) -> list[dict[str, Any]]:
    n = len(n_groups)
    ref = results[2 * n]
    rows = []
    for kind, part in (("ewh", results[:n]), ("pv", results[n : 2 * n])):
        for g, r in zip(n_groups, part, strict=True):
            rows.append(
                {
                    "grouped": kind,
                    "n_groups": int(g),
                    "pv_control": "on_off" if kind == "pv" and g < INDIVIDUAL_GROUPS else "ramp",
                    "energy_shed_kwh": float(r["energy_shed_kwh"]),
                    **guard_split(r),
                    "total_cost_eur": float(r["total_cost_eur"]),
                    "switches_per_ewh_per_day": float(r["switches_per_ewh_per_day"]),
                    "energy_shed_increase_pct": increase_pct(r["energy_shed_kwh"], ref["energy_shed_kwh"]),
                    "total_cost_increase_pct": increase_pct(r["total_cost_eur"], ref["total_cost_eur"]),
                }
            )
    return rows


# ---------------------------------------------------------------------------------- switching penalty
def switching_tasks(blocks: Blocks, base: dict[str, Any], c_sw_eur: Sequence[float]) -> list[Task]:
    """At 70 %: every switching penalty, then the no-DR (spot-only) schedule without penalty."""
    sweep = [loop(blocks, base, mode="perfect", penetration=STUDY_PENETRATION, c_sw_eur=c) for c in c_sw_eur]
    return [*sweep, loop(blocks, base, mode="no_dr", penetration=STUDY_PENETRATION, c_sw_eur=0.0)]


def switching_rows(c_sw_eur: Sequence[float], results: Sequence[Result]) -> list[dict[str, Any]]:
    ref = results[int(np.argmin(c_sw_eur))]
    return [
        {
            "c_sw_eur": float(c),
            "switches_per_ewh_per_day": float(r["switches_per_ewh_per_day"]),
            "switches_commanded_per_ewh_per_day": float(r["switches_commanded_per_ewh_per_day"]),
            "energy_shed_kwh": float(r["energy_shed_kwh"]),
            **guard_split(r),
            "total_cost_eur": float(r["total_cost_eur"]),
            "energy_shed_increase_pct": increase_pct(r["energy_shed_kwh"], ref["energy_shed_kwh"]),
            "total_cost_increase_pct": increase_pct(r["total_cost_eur"], ref["total_cost_eur"]),
        }
        for c, r in zip(c_sw_eur, results[: len(c_sw_eur)], strict=True)
    ]


# ------------------------------------------------------------------------------------------ Table II
def forecast_tasks(
    blocks: Blocks, base: dict[str, Any], penetration: float, seeds: Sequence[int]
) -> list[Task]:
    """Perfect, MPC and day-ahead at ``penetration`` for every seed (the same seed sets the initial SoC)."""
    return [
        loop(blocks, base, mode=m, penetration=penetration, seed=s)
        for s in seeds
        for m in ("perfect", "mpc", "day_ahead")
    ]


def _spread(values: Sequence[float | None]) -> dict[str, float | None]:
    v = np.array([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
        "min": float(v.min()),
        "max": float(v.max()),
        "n": int(v.size),
    }


def forecast_rows(penetration: float, seeds: Sequence[int], results: Sequence[Result]) -> dict[str, Any]:
    """Per seed and aggregated: increase of MPC and day-ahead over perfect in energy shed and total cost.

    ``perfect``, ``mpc`` and ``day_ahead`` also hold the seed means of the shed, its split (planned,
    guard) and the guard's heater energy [kWh].
    """
    out: dict[str, Any] = {"penetration_pct": 100.0 * penetration}
    split_keys: tuple[str, ...] = ("energy_shed_kwh", "energy_shed_planned_kwh", "energy_shed_realtime_kwh")
    split_keys += ("guard_heater_energy_kwh",)

    def means(j: int) -> dict[str, float]:
        rows = [results[3 * i + j] for i in range(len(seeds))]
        return {k: float(np.mean([float(r[k]) for r in rows])) for k in split_keys}

    out["perfect"] = {"mean": means(0)}
    for mode, j in (("mpc", 1), ("day_ahead", 2)):
        per_seed = []
        for i, s in enumerate(seeds):
            ref, r = results[3 * i], results[3 * i + j]
            per_seed.append(
                {
                    "seed": int(s),
                    "energy_shed_kwh": float(r["energy_shed_kwh"]),
                    **guard_split(r),
                    "energy_shed_perfect_kwh": float(ref["energy_shed_kwh"]),
                    "total_cost_eur": float(r["total_cost_eur"]),
                    "total_cost_perfect_eur": float(ref["total_cost_eur"]),
                    "energy_shed_increase_kwh": float(r["energy_shed_kwh"]) - float(ref["energy_shed_kwh"]),
                    "energy_shed_increase_pct": increase_pct(r["energy_shed_kwh"], ref["energy_shed_kwh"]),
                    "total_cost_increase_pct": increase_pct(r["total_cost_eur"], ref["total_cost_eur"]),
                    "violation_minutes": int(r["violation_minutes"]),
                    "missed_control_hours": int(r["missed_control_hours"]),
                    "fallback_hours": int(r["fallback_hours"]),
                }
            )
        shed = _spread([p["energy_shed_increase_pct"] for p in per_seed])
        cost = _spread([p["total_cost_increase_pct"] for p in per_seed])
        out[mode] = {
            "energy_shed_increase_pct": shed["mean"],
            "total_cost_increase_pct": cost["mean"],
            "energy_shed_increase_kwh": float(np.mean([p["energy_shed_increase_kwh"] for p in per_seed])),
            "mean": means(j),
            "energy_shed_increase_spread": shed,
            "total_cost_increase_spread": cost,
            "per_seed": per_seed,
        }
    return out


# ------------------------------------------------------------------- Table II per uncertainty mode
#: The modes of the forecast-uncertainty comparison: results.json name -> (closed-loop mode, uncertainty,
#: ``Scenario.pv_shed_mode``; ``None``: its default, ``planned`` for the deterministic modes and ``realtime``
#: for the uncertainty-aware ones). ``mpc_realtime_shed`` is deterministic MPC with the real-time shed of
#: the uncertainty-aware modes (what of their gain the shed alone brings), ``perfect_realtime_shed`` the
#: perfect-forecast plan with it (the reference of the same shed).
UNCERTAINTY_RUNS: dict[str, tuple[str, str, str | None]] = {
    "day_ahead": ("day_ahead", "deterministic", None),
    "mpc": ("mpc", "deterministic", None),
    "scenario_mpc": ("mpc", "scenario", None),
    "chance_mpc": ("mpc", "chance", None),
    "robust_mpc": ("mpc", "robust", None),
    "mpc_realtime_shed": ("mpc", "deterministic", "realtime"),
    "perfect_realtime_shed": ("perfect", "deterministic", "realtime"),
}
#: The uncertainty-aware modes of :data:`UNCERTAINTY_RUNS`.
UNCERTAINTY_AWARE = ("scenario_mpc", "chance_mpc", "robust_mpc")
#: Hot-water demand the controller is told: results.json name -> ``Scenario.draw_forecast``.
DEMANDS = {"known": "oracle", "learned": "learned"}


def uncertainty_tasks(
    blocks: Blocks, base: dict[str, Any], penetration: float, seeds: Sequence[int]
) -> list[Task]:
    """For every seed and demand: perfect, then each of :data:`UNCERTAINTY_RUNS`, at ``penetration``."""
    tasks = []
    for s in seeds:
        for draws in DEMANDS.values():
            tasks.append(
                loop(blocks, base, mode="perfect", penetration=penetration, seed=s, draw_forecast=draws)
            )
            for mode, unc, shed in UNCERTAINTY_RUNS.values():
                extra = {} if shed is None else {"pv_shed_mode": shed}
                tasks.append(
                    loop(
                        blocks,
                        base,
                        mode=mode,
                        penetration=penetration,
                        seed=s,
                        draw_forecast=draws,
                        uncertainty=unc,
                        **extra,
                    )
                )
    return tasks


def uncertainty_rows(seeds: Sequence[int], results: Sequence[Result]) -> dict[str, dict[str, Any]]:
    """Per mode of :data:`UNCERTAINTY_RUNS` and demand: the seed mean and spread of the increase of energy
    shed and total cost over perfect [%], the comfort overrides (forced-on minutes) and switches per EWH
    per day (results in the order of :func:`uncertainty_tasks`)."""
    per = 1 + len(UNCERTAINTY_RUNS)
    out: dict[str, dict[str, Any]] = {name: {} for name in UNCERTAINTY_RUNS}
    for d, demand in enumerate(DEMANDS):
        for m, name in enumerate(UNCERTAINTY_RUNS):
            rows = []
            for i in range(len(seeds)):
                at = (i * len(DEMANDS) + d) * per
                ref, r = results[at], results[at + 1 + m]
                rows.append((ref, r))
            shed = _spread([increase_pct(r["energy_shed_kwh"], ref["energy_shed_kwh"]) for ref, r in rows])
            cost = _spread([increase_pct(r["total_cost_eur"], ref["total_cost_eur"]) for ref, r in rows])
            out[name][demand] = {
                "energy_shed_increase_pct": shed,
                "total_cost_increase_pct": cost,
                "comfort_override_minutes": float(np.mean([float(r["forced_on_minutes"]) for _, r in rows])),
                "switches_per_ewh_per_day": float(
                    np.mean([float(r["switches_per_ewh_per_day"]) for _, r in rows])
                ),
                "unmet_hot_water_kwh": float(max(float(r["unmet_hot_water_kwh"]) for _, r in rows)),
                "energy_shed_kwh": float(np.mean([float(r["energy_shed_kwh"]) for _, r in rows])),
                "energy_shed_perfect_kwh": float(np.mean([float(ref["energy_shed_kwh"]) for ref, _ in rows])),
                "solve_seconds_per_request": float(
                    np.mean(
                        [float(r["solve_seconds"]) / max(float(r["control_hours"]), 1.0) for _, r in rows]
                    )
                ),
                "seeds": [int(x) for x in seeds],
            }
    return out


def forecast_uncertainty_entry(
    by_penetration: dict[str, dict[str, dict[str, Any]]], penetrations_pct: dict[str, float]
) -> dict[str, Any]:
    """results.json ``forecast_uncertainty``: one entry per mode, each per penetration key (``"70"``,
    ``"hosting_capacity"``) and demand (``known``, ``learned``); ``penetration_pct`` names the values."""
    out: dict[str, Any] = {name: {} for name in UNCERTAINTY_RUNS}
    for key, rows in by_penetration.items():
        for name in UNCERTAINTY_RUNS:
            out[name][key] = rows[name]
    out["penetration_pct"] = dict(penetrations_pct)
    if "70" in by_penetration:
        out["target_70"] = {demand: uncertainty_target(by_penetration["70"], demand) for demand in DEMANDS}
    return out


def uncertainty_target(rows: dict[str, dict[str, Any]], demand: str) -> dict[str, Any]:
    """The comparison's target at one penetration and demand (``rows`` of :func:`uncertainty_rows`): the
    uncertainty-aware mode of least mean shed increase among those whose mean cost increase is at most
    deterministic MPC's, and whether its shed increase is at most half of MPC's [%]; ``best_mode`` is
    ``None`` when none costs no more than MPC."""
    shed = {n: rows[n][demand]["energy_shed_increase_pct"]["mean"] for n in ("mpc", *UNCERTAINTY_AWARE)}
    cost = {n: rows[n][demand]["total_cost_increase_pct"]["mean"] for n in ("mpc", *UNCERTAINTY_AWARE)}
    mpc_shed, mpc_cost = shed["mpc"], cost["mpc"]
    fits: dict[str, float] = {}
    for n in UNCERTAINTY_AWARE:
        sh, co = shed[n], cost[n]
        if sh is not None and co is not None and mpc_cost is not None and co <= mpc_cost:
            fits[n] = sh
    best = min(fits, key=fits.__getitem__) if fits else None
    best_shed = None if best is None else fits[best]

    def over_same_shed(name: str | None) -> float | None:
        """``name``'s mean shed over the perfect plan's with the real-time shed [%]."""
        ref = rows.get("perfect_realtime_shed", {}).get(demand, {}).get("energy_shed_kwh")
        got = None if name is None else rows[name][demand].get("energy_shed_kwh")
        return None if ref is None or got is None else increase_pct(got, ref)

    return {
        "best_mode": best,
        "best_energy_shed_increase_pct": best_shed,
        "best_total_cost_increase_pct": None if best is None else cost[best],
        "mpc_energy_shed_increase_pct": mpc_shed,
        "mpc_total_cost_increase_pct": mpc_cost,
        "met": bool(best_shed is not None and mpc_shed is not None and best_shed <= 0.5 * mpc_shed),
        "best_over_perfect_realtime_shed_pct": over_same_shed(best),
        "mpc_realtime_shed_over_perfect_realtime_shed_pct": over_same_shed(
            "mpc_realtime_shed" if "mpc_realtime_shed" in rows else None
        ),
    }
