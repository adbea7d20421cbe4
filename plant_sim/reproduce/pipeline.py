"""The whole reproduction: which tasks run when, and every number of ``results.json``.

Table I is computed for several *configurations*: the headline one (the selected PV minute model, the
data's flexible energy) and, as sensitivities, each other PV minute model and each other daily flexible
energy of the heaters (default PV model). Per configuration:

1. a ``backflow_limit`` task derives ``p_min_kw`` for that PV model and heater demand (skipped when the
   user overrides ``p_min_kw``, which then applies to every configuration); beside it, from the start,
   the load-correlation search runs (:func:`~plant_sim.reproduce.hosting.k_section`; the outcome is
   physically monotone; no DR and no guard, so no ``p_min_kw``);
2. with that ``p_min_kw``, the DR search (:func:`~plant_sim.reproduce.hosting.scan_refine`: scan from the
   DACHCZ capacity, then refinement; no monotonicity assumed) runs; it judges the three DR criteria
   (:data:`~plant_sim.reproduce.sweeps.DR_CRITERIA`) on the same closed-loop runs.

The independent runs (losses, grouping, switching penalty, Table II at 70 %) use the headline
configuration and its ``p_min_kw``; they are queued as soon as it is known. Everything goes into one
:class:`~plant_sim.reproduce.queue.TaskQueue`: each search round is queued the moment the previous one is
answered, and Table II at the DR hosting capacity the moment the headline DR search ends, so no worker
waits for a round while work is left. Identical tasks (a DR search point on the losses grid) run once.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Generator
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from plant_sim.devices.ewh import EwhParams
from plant_sim.grid.feeder import REFERENCE_P_MAX_KW
from plant_sim.inputs.feeder_year import UserFiles
from plant_sim.inputs.pv_minute import PV_MINUTE_MODELS
from plant_sim.loop.registration import CONTROLLER_MODES
from plant_sim.reproduce import sweeps
from plant_sim.reproduce.cache import CachedRunner
from plant_sim.reproduce.hosting import ScanResult, SearchResult, k_section, scan_refine
from plant_sim.reproduce.queue import TaskQueue
from plant_sim.reproduce.scenarios import STUDY_PENETRATION, Variant, make_variant
from plant_sim.studies.dachcz import dachcz_hosting_capacity, kwp_per_household_at_penetration, penetration

#: Queue priorities (lower runs first): the headline chain, what waits for it, the sensitivities, sweeps.
PRIORITY_SEARCH, PRIORITY_AFTER_SEARCH, PRIORITY_SENSITIVITY, PRIORITY_SWEEP = 0, 1, 2, 3

#: The paper's published numbers, for the report's "paper" column. The paper gives one DR number, under its
#: own wording (voltage only: it sheds "in extreme situations also some PV generation").
PAPER = {
    "hosting_capacity_pct": {"dachcz": 28.57, "load_correlation": 39.97, "dr": 52.78},
    "kwp_per_household": {"dachcz": 0.865, "load_correlation": 1.209, "dr": 1.597},
    "losses_pct_at_zero_pv": 1.81,
    "min_loss_penetration_pct": 24.1,
    "dr_first_needed_above_pct": 40.0,
    "no_dr_switches_per_ewh_per_day": 4.47,
    "mpc_vs_perfect": {"energy_shed_increase_pct": 4.17, "total_cost_increase_pct": 1.07},
    "day_ahead_vs_perfect": {"energy_shed_increase_pct": 29.61, "total_cost_increase_pct": 7.61},
    "passive_peak_kw": 220.0,
    "flexible_energy_kwh_per_day": 360.0,
}


#: The closed loops' answer deadline [s]: a wall-clock backstop far above the longest work-limited solve
#: (docs/decisions.md #17); the solver gets about 70 % of it as its time limit.
DEADLINE_S = 300.0
#: The solver's work limit in the reproduction [branch-and-bound nodes per HiGHS MIP run]: about what the
#: hardest solves (whole-group on/off PV at 70 %) reach in a few seconds on a 2-core AMD EPYC.
MIP_MAX_NODES = 300


#: Scenario fields a study may set for all its closed-loop tasks (:attr:`Settings.closed_loop`).
CLOSED_LOOP_FIELDS = (
    "n_ewh_groups",
    "n_pv_groups",
    "c_sw_eur",
    "ewh_p_rated_kw",
    "ewh_storage_h",
    "ewh_hot_water_season",
)


@dataclass(frozen=True)
class Settings:
    """Inputs of a reproduction besides the variant.

    Attributes
    ----------
    p_min_kw : backflow limit for every configuration [kW]; ``None`` derives it per configuration
        (``backflow_limit`` tasks, docs/decisions.md #5).
    p_min_quantile : share of violating minutes allowed above a derived ``p_min_kw`` [-] (0: safe).
    p_max_kw : transformer import limit [kW]; ``None``: the reference's 220 kW, or the rating of the
        ``feeder_file``'s transformer where its net has one.
    data_seed : seed of the reference year's disaggregation [-].
    curtailment_limit_pct : PV shed (planned + guard) allowed at the DR hosting capacity, as a share of the
        year's available PV energy [%] (EnWG §11 (2) "Spitzenkappung": 3).
    pv_minute_model : the headline PV minute model (:data:`PV_MINUTE_MODELS`).
    flexible_energy_kwh_per_day : the heaters' daily hot-water energy, feeder total, of the headline
        configuration [kWh/day]; ``None`` = the data's (heaters x households per heater x 1.03 kWh).
    sensitivity_flexible_energy_kwh_per_day : further flexible energies for Table I as sensitivities
        (default PV model) [kWh/day]; the paper states 360 (20 x 4.5 kW x 4 h).
    sensitivity : run the sensitivities (other PV models, other flexible energies) at all.
    deadline_s : answer deadline of every controller request of the closed loops [s], the wall-clock
        backstop of the solver; with the work limit it does not bind (every solve ends by its optimum or
        its work limit well before), so the numbers do not depend on the machine's speed or load.
    solver_mip_max_nodes : the controller service's work limit (:class:`api.settings.Settings`
        ``solver_mip_max_nodes``) [branch-and-bound nodes per HiGHS MIP run]: a solve that has not
        proven its optimum by then answers with its incumbent (counted in ``controller_answers``).
        ``None``: no work limit; the deadline stops the solves and the numbers depend on the machine.
    controller_modes : the controller modes compared (docs/controller.md "Controller modes"); ``None``:
        the variant's (:attr:`~plant_sim.reproduce.scenarios.Variant.controller_modes`). The paper's
        ``transformer`` mode is always the headline configuration, each other mode listed gets a DR search
        of its own (the load-correlation capacity does not depend on the controller).
    best_mode_studies : run the grouping, the switching penalty and Table II at 70 % also in the best
        controller mode, when it is not the paper's; ``None``: the variant's
        (:attr:`~plant_sim.reproduce.scenarios.Variant.best_mode_studies`).
    k : penetrations per search round (default: the engine's workers) [-].
    feeder_file : the feeder studied (a feeder file or a pandapower net's JSON,
        :func:`plant_sim.grid.feeder_io.read_network`); ``None``: the reference feeder. The embedded year
        is mapped onto its households; on a feeder stronger than the reference the searches' range, steps
        and resolutions scale with its DACHCZ capacity (:func:`penetration_scale`).
    user_files : the user's own load, PV, price (and hot-water) files
        (:class:`plant_sim.inputs.feeder_year.UserFiles`, formats in ``docs/data.md``), which must span a
        year; ``None``: the embedded year.
    closed_loop : scenario fields every closed-loop task of the study takes, as ``(name, value)`` pairs
        among :data:`CLOSED_LOOP_FIELDS` (groups, the switching penalty, the heaters' size, the hot-water
        season); ``()``: the defaults (individual control, no penalty, the reference heaters, flat
        demand).
    forecast_uncertainty : also run the forecast-uncertainty comparison: Table II per uncertainty mode
        (day-ahead, deterministic MPC, scenario, chance and robust MPC) with known and learned hot-water
        demand, over the variant's ``uncertainty_seeds``, at 70 % and at the DR hosting capacity, on its
        ``uncertainty_blocks`` (results.json ``forecast_uncertainty``). Off by default: it takes the
        reproduction past its time budget (docs/reproduction.md).
    table1_only : run only Table I (DACHCZ, load correlation, the DR searches per controller mode, their
        runs at 70 % and above the DR capacity): ``pvdr hosting-capacity``'s study. The losses, grouping,
        switching penalty and Table II are left out.
    """

    p_min_kw: float | None = None
    p_min_quantile: float = 0.0
    p_max_kw: float | None = None
    data_seed: int = 0
    curtailment_limit_pct: float = 3.0
    pv_minute_model: str = "wvm"
    flexible_energy_kwh_per_day: float | None = None
    sensitivity_flexible_energy_kwh_per_day: tuple[float, ...] = (360.0,)
    sensitivity: bool = True
    deadline_s: float = DEADLINE_S
    solver_mip_max_nodes: int | None = MIP_MAX_NODES
    controller_modes: tuple[str, ...] | None = None
    best_mode_studies: bool | None = None
    k: int | None = None
    feeder_file: str | None = None
    user_files: UserFiles | None = None
    table1_only: bool = False
    forecast_uncertainty: bool = False
    closed_loop: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        problems = []
        if self.pv_minute_model not in PV_MINUTE_MODELS:
            problems.append(
                f"pv_minute_model must be one of {PV_MINUTE_MODELS}, got {self.pv_minute_model!r}"
            )
        if not (math.isfinite(self.deadline_s) and self.deadline_s > 0):
            problems.append(f"deadline_s must be > 0, got {self.deadline_s}")
        nodes = self.solver_mip_max_nodes
        if nodes is not None and (isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 1):
            problems.append(f"solver_mip_max_nodes must be None or an integer >= 1, got {nodes!r}")
        if not (math.isfinite(self.curtailment_limit_pct) and self.curtailment_limit_pct >= 0):
            problems.append(f"curtailment_limit_pct must be >= 0, got {self.curtailment_limit_pct}")
        if self.p_max_kw is not None and not (math.isfinite(self.p_max_kw) and self.p_max_kw > 0):
            problems.append(f"p_max_kw must be > 0 kW, got {self.p_max_kw}")
        if not 0.0 <= self.p_min_quantile < 1.0:
            problems.append(f"p_min_quantile must be in [0, 1), got {self.p_min_quantile}")
        flex = [self.flexible_energy_kwh_per_day, *self.sensitivity_flexible_energy_kwh_per_day]
        if any(x is not None and not (math.isfinite(x) and x > 0) for x in flex):
            problems.append(f"flexible energies must be > 0 kWh/day, got {flex}")
        bad = [m for m in self.controller_modes or () if m not in CONTROLLER_MODES]
        if bad:
            problems.append(f"controller_modes must be among {list(CONTROLLER_MODES)}, got {bad}")
        bad_fields = sorted(k for k, _ in self.closed_loop if k not in CLOSED_LOOP_FIELDS)
        if bad_fields:
            problems.append(f"closed_loop fields must be among {list(CLOSED_LOOP_FIELDS)}, got {bad_fields}")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True)
class Configuration:
    """One configuration of Table I.

    Attributes
    ----------
    name : label (``"wvm"``, ``"point_sensor, 360 kWh/day"`` ...).
    pv_minute_model : PV minute model of every task.
    flexible_energy_kwh_per_day : heaters' daily hot-water energy, feeder total [kWh/day].
    ewh_demand_kwh_per_household_day : the same per household [kWh/day]; ``None`` keeps the data's default
        (the scenario field is then not set).
    headline : the headline configuration (its numbers are the top-level ones of ``results.json``).
    scan_step, margin_steps : the DR search's scan step [-] and margin [-].
    resolution : the DR search's final bracket per DR criterion [-].
    lc_resolution : the load-correlation search's final bracket [-].
    scan_from_dachcz : the DR scan starts at the DACHCZ capacity (else at the first multiple of the step
        at or above it).
    controller_mode : the controller's mode in the DR runs (:data:`CONTROLLER_MODES`).
    """

    name: str
    pv_minute_model: str
    flexible_energy_kwh_per_day: float
    ewh_demand_kwh_per_household_day: float | None
    headline: bool
    scan_step: float
    resolution: tuple[tuple[str, float], ...]
    margin_steps: int
    lc_resolution: float
    scan_from_dachcz: bool
    controller_mode: str = "transformer"

    def demand_kwh_per_household_day(self) -> float:
        """Hot-water energy per household and day [kWh]."""
        d = self.ewh_demand_kwh_per_household_day
        return float(EwhParams().demand_kwh_per_household_day) if d is None else float(d)

    def scan_start(self, dachcz: float) -> float:
        """The DR scan's first point for a DACHCZ capacity ``dachcz`` [-]."""
        if self.scan_from_dachcz:
            return dachcz
        return math.ceil(dachcz / self.scan_step - 1e-9) * self.scan_step

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["ewh_demand_kwh_per_household_day"] = self.demand_kwh_per_household_day()
        for key in ("scan_step", "lc_resolution"):
            d[f"{key}_pct"] = 100.0 * d.pop(key)
        d["resolution_pct"] = {c: 100.0 * r for c, r in d.pop("resolution")}
        return d


def flexible_energy_kwh_per_day(demand_kwh_per_household_day: float, households_with_ewh: int) -> float:
    """The heaters' daily hot-water energy, feeder total [kWh/day] (ours: 200 x 1.03 = 206)."""
    return float(demand_kwh_per_household_day) * int(households_with_ewh)


def demand_for_flexible_energy(flexible_kwh_per_day: float, households_with_ewh: int) -> float:
    """Hot-water energy per household and day that gives the feeder total ``flexible_kwh_per_day`` [kWh]."""
    return float(flexible_kwh_per_day) / int(households_with_ewh)


def flex_key(value_kwh_per_day: float) -> str:
    """The key of a flexible energy in ``results.json`` (``"206"``, ``"360"``)."""
    return f"{round(float(value_kwh_per_day), 1):g}"


#: The reference feeder's DACHCZ capacity [-]: the searches' steps are set for a feeder of this strength.
REFERENCE_DACHCZ = 0.2857


def penetration_scale(dachcz: float) -> float:
    """Factor on the searches' range, steps and resolutions for a feeder of DACHCZ capacity ``dachcz`` [-]:
    1 up to the reference's (28.57 %), above it in proportion, so a feeder that takes four times the PV is
    searched with the same number of points."""
    return max(1.0, float(dachcz) / REFERENCE_DACHCZ)


def scaled_variant(v: Variant, scale: float) -> Variant:
    """``v`` with its searches' upper end, scan steps and resolutions times ``scale`` (1: ``v`` itself)."""
    if scale == 1.0:
        return v

    def times(x: float | None) -> float | None:
        return None if x is None else x * scale

    return replace(
        v,
        search_hi_pct=v.search_hi_pct * scale,
        scan_step_pct=v.scan_step_pct * scale,
        resolution_pct=v.resolution_pct * scale,
        secondary_resolution_pct=v.secondary_resolution_pct * scale,
        sensitivity_scan_step_pct=v.sensitivity_scan_step_pct * scale,
        sensitivity_resolution_pct=v.sensitivity_resolution_pct * scale,
        mode_scan_step_pct=times(v.mode_scan_step_pct),
        mode_resolution_pct=times(v.mode_resolution_pct),
    )


def controller_modes(st: Settings, v: Variant) -> tuple[str, ...]:
    """The controller modes a reproduction compares: the settings', else the variant's."""
    return v.controller_modes if st.controller_modes is None else st.controller_modes


def best_mode_studies(st: Settings, v: Variant) -> bool:
    """Whether the grouping, the switching penalty and Table II at 70 % also run in the best mode."""
    return v.best_mode_studies if st.best_mode_studies is None else bool(st.best_mode_studies)


def configurations(st: Settings, v: Variant, households_with_ewh: int) -> list[Configuration]:
    """The headline configuration, then the sensitivities (other PV models, other flexible energies)."""
    default_flex = flexible_energy_kwh_per_day(EwhParams().demand_kwh_per_household_day, households_with_ewh)
    flex = default_flex if st.flexible_energy_kwh_per_day is None else float(st.flexible_energy_kwh_per_day)
    demand = (
        None
        if st.flexible_energy_kwh_per_day is None
        else demand_for_flexible_energy(flex, households_with_ewh)
    )

    def cfg(
        model: str, fl: float, dem: float | None, headline: bool, mode: str = "transformer"
    ) -> Configuration:
        name = model if flex_key(fl) == flex_key(flex) else f"{model}, {flex_key(fl)} kWh/day"
        if mode != "transformer":
            name = f"{name}, {mode}"
        if headline:
            step, margin = v.scan_step_pct, v.scan_margin_steps
            res = {c: v.secondary_resolution_pct for c in sweeps.DR_CRITERIA} | {"dr": v.resolution_pct}
        elif mode != "transformer":
            step = v.mode_scan_step_pct or v.sensitivity_scan_step_pct
            margin = v.sensitivity_margin_steps
            res = dict.fromkeys(sweeps.DR_CRITERIA, v.mode_resolution_pct or v.sensitivity_resolution_pct)
        else:
            step, margin = v.sensitivity_scan_step_pct, v.sensitivity_margin_steps
            res = dict.fromkeys(sweeps.DR_CRITERIA, v.sensitivity_resolution_pct)
        return Configuration(
            name,
            model,
            fl,
            dem,
            headline,
            step / 100.0,
            tuple((c, res[c] / 100.0) for c in sweeps.DR_CRITERIA),
            margin,
            v.resolution_pct / 100.0,
            headline,
            mode,
        )

    out = [cfg(st.pv_minute_model, flex, demand, True)]
    out += [
        cfg(st.pv_minute_model, flex, demand, False, mode)
        for mode in controller_modes(st, v)
        if mode != "transformer"
    ]
    if not st.sensitivity:
        return out
    out += [cfg(m, flex, demand, False) for m in PV_MINUTE_MODELS if m != st.pv_minute_model]
    seen = {flex_key(flex)}
    for fl in st.sensitivity_flexible_energy_kwh_per_day:
        if flex_key(fl) in seen:
            continue
        seen.add(flex_key(fl))
        out.append(
            cfg(st.pv_minute_model, float(fl), demand_for_flexible_energy(fl, households_with_ewh), False)
        )
    return out


def controller_answers(results: list[dict[str, Any]]) -> dict[str, Any]:
    """How the controller answered over all closed-loop runs: counts per decision source.

    ``optimal`` = proven optimal; ``incumbent`` = best plan at the solver's time limit (depends on the
    machine's speed and load); ``previous_plan`` / ``safe_rule`` = the service's fallbacks.
    """
    sources: dict[str, int] = {}
    runs_with_fallback = 0
    for r in results:
        if "decision_sources" not in r:
            continue
        for k, v in dict(r["decision_sources"]).items():
            sources[k] = sources.get(k, 0) + int(v)
        runs_with_fallback += int(int(r.get("fallback_hours", 0)) > 0)
    total = sum(sources.values())
    return {
        "answers": total,
        "by_source": sources,
        "optimal_share": sources.get("optimal", 0) / total if total else 1.0,
        "runs_with_fallback": runs_with_fallback,
        "runs": sum(1 for r in results if "decision_sources" in r),
    }


def p_min_entry(result: dict[str, Any] | None, override_kw: float | None) -> dict[str, Any]:
    """The backflow limit of a configuration: derived (a ``backflow_limit`` result) or the user's."""
    if override_kw is not None:
        return {"p_min_kw": float(override_kw), "derived": False, "quantile": None}
    assert result is not None
    return {
        "p_min_kw": float(result["p_min_kw"]),
        "derived": True,
        "quantile": float(result["quantile"]),
        "n_violating_minutes": int(result["n_violating_minutes"]),
        "penetrations_pct": [float(p) for p in result["penetrations_pct"]],
    }


def _row_at(rows: list[dict[str, Any]], pen: float) -> dict[str, Any] | None:
    for row in rows:
        if abs(float(row["penetration_pct"]) - 100.0 * pen) < 1e-6:
            return row
    return None


def dr_points(scan: ScanResult, rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per DR criterion: the evaluated run at its hosting capacity and at its first failure above it.

    ``at`` is ``None`` when the capacity is the search's floor (zero PV: nothing runs, nothing is shed);
    ``first_failure_above`` is ``None`` when the criterion never failed (capped).
    """
    out = {}
    for name, b in scan.criteria.items():
        out[name] = {
            "penetration_pct": 100.0 * b.value,
            "at": _row_at(rows, b.value),
            "first_failure_above": None if b.capped else _row_at(rows, b.hi),
        }
    return out


def table1_entry(
    cfg: Configuration,
    dachcz_pct: float,
    dachcz_kwp_hh: float,
    lc: SearchResult,
    lc_rows: list[dict[str, Any]],
    dr: ScanResult,
    dr_rows: list[dict[str, Any]],
    p_min: dict[str, Any],
    capacity_factor: float,
    consumption_kwh_per_household_year: float,
) -> dict[str, Any]:
    """Table I of one configuration and its searches, as in ``results.json`` (pure)."""
    hc = {"dachcz": dachcz_pct, "load_correlation": 100.0 * lc.value}
    hc.update({c: 100.0 * dr.value(c) for c in sweeps.DR_CRITERIA})
    kwp = {
        key: (
            dachcz_kwp_hh
            if key == "dachcz"
            else kwp_per_household_at_penetration(
                val / 100.0, capacity_factor, consumption_kwh_per_household_year
            )
        )
        for key, val in hc.items()
    }
    rows = sorted(dr_rows, key=lambda r: float(r["penetration_pct"]))
    points = dr_points(dr, rows)
    at = points["dr"]["at"]
    return {
        "configuration": cfg.to_dict(),
        "pv_minute_model": cfg.pv_minute_model,
        "flexible_energy_kwh_per_day": cfg.flexible_energy_kwh_per_day,
        "ewh_demand_kwh_per_household_day": cfg.demand_kwh_per_household_day(),
        "consumption_kwh_per_household_year": consumption_kwh_per_household_year,
        "p_min_kw": p_min,
        "hosting_capacity_pct": hc,
        "kwp_per_household": kwp,
        "dr_shed_pct_at_hosting_capacity": float(at["shed_pct_of_available"]) if at else 0.0,
        "dr_shed_kwh_at_hosting_capacity": float(at["energy_shed_kwh"]) if at else 0.0,
        "dr_at_hosting_capacity": points,
        "hosting_search": {
            "load_correlation": {
                **lc.to_dict(),
                "monotone_by_physics": True,
                "runs": sorted(lc_rows, key=lambda r: float(r["penetration_pct"])),
            },
            "dr": {**dr.to_dict(), "monotone_by_physics": False, "runs": rows},
        },
    }


#: Penetration of the controller modes' shed comparison [-] (the grouping and forecast studies' 70 %).
MODE_SHED_PENETRATION = STUDY_PENETRATION
#: How far above a mode's DR hosting capacity its voltage safety is probed [-] (5 percentage points).
MODE_PROBE_ABOVE = 0.05


def mode_points(p_dr: float, cap: float = 1.0) -> list[float]:
    """The extra DR runs of a controller mode: at :data:`MODE_SHED_PENETRATION` and 5 points above its DR
    hosting capacity ``p_dr`` (capped at ``cap``: 100 %, or the upper end of a stronger feeder's search)
    [-]."""
    return [MODE_SHED_PENETRATION, min(cap, round(p_dr + MODE_PROBE_ABOVE, 6))]


def mode_limits(
    mode: str, p_min: dict[str, Any], backflow: dict[str, Any] | None, st: Settings
) -> dict[str, Any]:
    """Scenario limits of a feeder-aware controller mode (docs/decisions.md, "controller modes in the
    reproduction").

    ``feeder_heads``: each head's limit from the same derivation as ``p_min_kw`` (the ``backflow_limit``
    task's ``p_min_head_kw``); ``voltage``: the voltage rows protect the feeder. In both the transformer's
    own limit is its rating in reverse (``-p_max_kw``): the head rows and the voltage rows take over what
    ``p_min_kw`` stands in for in the paper's mode.
    """
    out: dict[str, Any] = {"controller_mode": mode, "p_min_kw": -float(st.p_max_kw or REFERENCE_P_MAX_KW)}
    if mode == "feeder_heads":
        if backflow is None or "p_min_head_kw" not in backflow:
            raise ValueError(
                "controller mode feeder_heads needs derived head limits; a given p_min_kw has none "
                "(leave p_min_kw unset)"
            )
        out["p_min_head_kw"] = tuple(float(x) for x in backflow["p_min_head_kw"])
    return out


def controller_mode_entry(
    entry: dict[str, Any], points: list[float], outs: list[dict[str, Any]], limit_pct: float
) -> dict[str, Any]:
    """One controller mode's line of the comparison (pure): Table I's numbers, the shed at 70 % and the
    minutes over the 3 % rise 5 points above the DR hosting capacity."""
    at70, above = outs
    return {
        "hosting_capacity_pct": entry["hosting_capacity_pct"],
        "dr_shed_pct_at_hosting_capacity": entry["dr_shed_pct_at_hosting_capacity"],
        "dr_shed_kwh_at_hosting_capacity": entry["dr_shed_kwh_at_hosting_capacity"],
        "energy_shed_kwh_at_70_pct": float(at70["energy_shed_kwh"]),
        "energy_shed_pct_at_70_pct": sweeps.shed_pct_of_available(at70),
        "probe_penetration_pct": 100.0 * points[1],
        "minutes_over_limit_5_points_above_hosting_capacity": int(above["violation_minutes"]),
        "linear_rise_in_violations_5_points_above": above.get("linear_rise_in_violations"),
        "at_70_pct": sweeps.dr_run_row(points[0], at70, limit_pct),
        "above_hosting_capacity": sweeps.dr_run_row(points[1], above, limit_pct),
        "p_min_kw": entry["p_min_kw"],
        "configuration": entry["configuration"],
        "hosting_search": entry["hosting_search"]["dr"],
    }


def best_controller_mode(modes: dict[str, dict[str, Any]]) -> str:
    """The mode with the highest DR hosting capacity; ties go to the least shed at 70 %, then to the
    paper's mode."""
    order = {m: i for i, m in enumerate(CONTROLLER_MODES)}
    return min(
        modes,
        key=lambda m: (
            -modes[m]["hosting_capacity_pct"]["dr"],
            modes[m]["energy_shed_kwh_at_70_pct"],
            order.get(m, len(order)),
        ),
    )


def best_mode_entry(
    queued: dict[str, Any],
    results: list[dict[str, Any]] | None,
    v: Variant,
    best: str,
    head_mode: str,
) -> dict[str, Any]:
    """``results.json``'s ``best_controller_mode_studies`` (pure): the grouping, the switching penalty and
    Table II at 70 % of the best controller mode, in the layout of the headline's ``grouping``,
    ``switching_penalty`` and ``mpc_vs_perfect`` / ``day_ahead_vs_perfect``.

    ``status`` says why a part is absent: ``paper_mode`` (the best mode is the headline's, whose studies are
    the top-level ones), ``not_run`` (switched off, ``pvdr reproduce --best-mode-studies``).
    """
    if best == head_mode:
        return {"controller_mode": best, "status": "paper_mode"}
    if not queued or results is None:
        return {"controller_mode": best, "status": "not_run"}
    if queued["mode"] != best:
        raise RuntimeError(f"best-mode studies ran in {queued['mode']}, the comparison picks {best}")
    n = queued["n"]
    group_r = results[: n["group"]]
    sw_r = results[n["group"] : n["group"] + n["sw"]]
    fc70 = sweeps.forecast_rows(STUDY_PENETRATION, v.forecast_seeds, results[n["group"] + n["sw"] :])

    return {
        "controller_mode": best,
        "status": "run",
        "grouping": sweeps.grouping_rows(v.n_groups, group_r),
        "switching_penalty": sweeps.switching_rows(v.c_sw_eur, sw_r),
        "mpc_vs_perfect": table2_entry("mpc", [fc70]),
        "day_ahead_vs_perfect": table2_entry("day_ahead", [fc70]),
    }


def table2_entry(kind: str, per_penetration: list[dict[str, Any]]) -> dict[str, Any]:
    """One line of Table II (``kind`` ``mpc`` or ``day_ahead``) from the forecast rows per penetration, the
    first at :data:`STUDY_PENETRATION` (pure)."""
    fc70 = per_penetration[0]
    return {
        "energy_shed_increase_pct": fc70[kind]["energy_shed_increase_pct"],
        "total_cost_increase_pct": fc70[kind]["total_cost_increase_pct"],
        "at_penetration_pct": 100.0 * STUDY_PENETRATION,
        "per_penetration": per_penetration,
    }


@dataclass
class _ConfigRun:
    """Book-keeping of one configuration while its tasks run."""

    cfg: Configuration
    base: dict[str, Any]
    consumption: float
    dachcz_pct: float
    priority: int
    p_min: dict[str, Any] | None = None
    searches: dict[str, Generator[list[float], Any, Any]] = field(default_factory=dict)
    rows: dict[str, list[dict[str, Any]]] = field(default_factory=lambda: {"load_correlation": [], "dr": []})
    rounds: dict[str, int] = field(default_factory=lambda: {"load_correlation": 0, "dr": 0})
    found: dict[str, Any] = field(default_factory=dict)


def reproduce(
    variant_name: str,
    runner: CachedRunner,
    settings: Settings | None = None,
    say: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the reproduction and return the content of ``results.json`` (the figures and the report are
    written by :mod:`plant_sim.reproduce.run`).

    Parameters
    ----------
    variant_name : ``full``, ``quick`` or ``smoke``.
    runner : runs batches of tasks on an engine through the cache.
    settings : limits, seeds, the curtailment limit, the PV model and the sensitivities.
    say : called with a short message at each step (the CLI prints it).
    """
    from plant_sim.grid.feeder_io import feeder_to_dict, load_reference_feeder, read_network
    from plant_sim.inputs.feeder_year import YEAR_DAYS, year_on_feeder

    t0 = time.perf_counter()
    say = say or (lambda _m: None)
    st = settings or Settings()
    if st.feeder_file is None:
        feeder = load_reference_feeder()
        feeder_text = ""
    else:
        feeder = read_network(st.feeder_file)
        say(f"feeder {feeder.name}: {feeder.n_load_bus} buses, {int(feeder.households.sum())} households")
        feeder_text = json.dumps(feeder_to_dict(feeder), sort_keys=True, separators=(",", ":"))
    if st.user_files is not None:
        say(f"own data: {Path(st.user_files.load).name}, {Path(st.user_files.pv).name}, "
            f"{Path(st.user_files.prices).name}")  # fmt: skip
    year = year_on_feeder(
        feeder if st.feeder_file is not None else None,
        seed=st.data_seed,
        pv_minute_model=st.pv_minute_model,
        files=st.user_files,
        min_days=YEAR_DAYS if st.user_files is not None else 1,
    )
    data_text = st.user_files.to_text() if st.user_files is not None else ""
    if st.p_max_kw is None:
        st = replace(st, p_max_kw=feeder.p_max_kw)
    dachcz = dachcz_hosting_capacity(feeder)
    cf = year.capacity_factor
    v: Variant = make_variant(variant_name, year.day_start, year.pv_p_kw_per_kwp)
    if st.feeder_file is not None or st.user_files is not None:
        cons0 = year.passive_kwh_per_household_year + 365.0 * EwhParams().demand_kwh_per_household_day
        v = scaled_variant(v, penetration_scale(penetration(dachcz.kwp_per_household, cf, cons0)))
    blocks = v.blocks
    k = st.k or max(1, int(getattr(runner.engine, "n_workers", 1)))
    households_with_ewh = int(np.sum(feeder.households[feeder.has_ewh]))
    hi = v.search_hi_pct / 100.0
    limit = st.curtailment_limit_pct
    uncertainty_blocks = v.uncertainty_blocks or v.forecast_blocks

    runs: dict[str, _ConfigRun] = {}
    for cfg in configurations(st, v, households_with_ewh):
        base: dict[str, Any] = {
            "p_max_kw": st.p_max_kw,
            "seed": 0,
            "data_seed": st.data_seed,
            "deadline_s": st.deadline_s,
        }
        if st.solver_mip_max_nodes is not None:
            base["solver_mip_max_nodes"] = st.solver_mip_max_nodes
        base["pv_minute_model"] = cfg.pv_minute_model
        if feeder_text:
            base["feeder"] = feeder_text
        if data_text:
            base["data"] = data_text
        base.update(dict(st.closed_loop))
        if cfg.ewh_demand_kwh_per_household_day is not None:
            base["ewh_demand_kwh_per_household_day"] = cfg.ewh_demand_kwh_per_household_day
        cons = year.passive_kwh_per_household_year + 365.0 * cfg.demand_kwh_per_household_day()
        runs[cfg.name] = _ConfigRun(
            cfg,
            base,
            cons,
            100.0 * penetration(dachcz.kwp_per_household, cf, cons),
            PRIORITY_SEARCH if cfg.headline or cfg.controller_mode != "transformer" else PRIORITY_SENSITIVITY,
        )
    head = next(c for c in runs.values() if c.cfg.headline)

    got: dict[str, list[dict[str, Any]]] = {}
    every: list[dict[str, Any]] = []
    queue = TaskQueue(runner)
    make = {
        "load_correlation": lambda c, p: sweeps.load_correlation_task(v.search_blocks, c.base, p),
        "dr": lambda c, p: sweeps.dr_task(v.search_blocks, c.base, p),
    }

    def outcome(name: str, r: dict[str, Any]) -> object:
        return (
            sweeps.load_correlation_passes(r) if name == "load_correlation" else sweeps.dr_criteria(r, limit)
        )

    def row(name: str, p: float, r: dict[str, Any]) -> dict[str, Any]:
        if name == "load_correlation":
            return sweeps.load_correlation_run_row(p, r)
        return sweeps.dr_run_row(p, r, limit)

    def collect(key: str) -> Callable[[list[dict[str, Any]]], None]:
        def done(out: list[dict[str, Any]]) -> None:
            got[key] = out
            every.extend(out)

        return done

    def search_round(c: _ConfigRun, name: str, points: list[float]) -> None:
        c.rounds[name] += 1
        pts = ", ".join(f"{100 * p:.2f}" for p in points)
        say(f"[{c.cfg.name}] {name} search, round {c.rounds[name]}: {pts} %")
        queue.add(
            [make[name](c, p) for p in points],
            c.priority,
            lambda outs: search_answered(c, name, points, outs),
        )

    def search_answered(c: _ConfigRun, name: str, points: list[float], outs: list[dict[str, Any]]) -> None:
        every.extend(outs)
        c.rows[name].extend(row(name, p, r) for p, r in zip(points, outs, strict=True))
        try:
            nxt = c.searches[name].send([outcome(name, r) for r in outs])
        except StopIteration as stop:
            c.found[name] = stop.value
            search_done(c, name, stop.value)
            return
        search_round(c, name, nxt)

    def search_done(c: _ConfigRun, name: str, res: Any) -> None:  # SearchResult or ScanResult
        if name == "load_correlation":
            say(f"[{c.cfg.name}] load correlation search done: {100 * res.value:.2f} %")
            return
        vals = ", ".join(f"{crit} {100 * res.value(crit):.2f} %" for crit in sweeps.DR_CRITERIA)
        flag = " (non-monotone outcomes)" if res.non_monotone else ""
        say(f"[{c.cfg.name}] DR search done: {vals}{flag}")
        p_dr = res.value("dr")
        if c.cfg.headline or c.cfg.controller_mode != "transformer":
            points = mode_points(p_dr, max(1.0, hi))
            say(f"[{c.cfg.name}] DR runs at " + ", ".join(f"{100 * p:.2f}" for p in points) + " %")
            queue.add([make["dr"](c, p) for p in points], c.priority, mode_points_done(c, points))
        if c.cfg.headline and p_dr > 0 and not st.table1_only:
            tasks = sweeps.forecast_tasks(v.forecast_blocks, c.base, p_dr, v.forecast_seeds_at_dr)
            say(f"Table II at the DR hosting capacity ({100 * p_dr:.2f} %): {len(tasks)} tasks")
            queue.add(tasks, PRIORITY_AFTER_SEARCH, collect("fc_dr"))
            if st.forecast_uncertainty:
                tasks = sweeps.uncertainty_tasks(uncertainty_blocks, c.base, p_dr, v.uncertainty_seeds)
                say(f"forecast uncertainty at the DR hosting capacity: {len(tasks)} tasks")
                queue.add(tasks, PRIORITY_AFTER_SEARCH, collect("fu_dr"))

    def mode_points_done(c: _ConfigRun, points: list[float]) -> Callable[[list[dict[str, Any]]], None]:
        def done(outs: list[dict[str, Any]]) -> None:
            c.found["mode_points"] = (points, outs)
            done_all = all("mode_points" in o.found for o in mode_runs)
            if best_mode_studies(st, v) and not st.table1_only and done_all:
                queue_best_mode()

        return done

    best_studies: dict[str, Any] = {}

    def queue_best_mode() -> None:
        """Grouping, switching-penalty and Table II runs at 70 % in the best mode (when not the paper's)."""
        ranking = {
            o.cfg.controller_mode: {
                "hosting_capacity_pct": {"dr": 100.0 * o.found["dr"].value("dr")},
                "energy_shed_kwh_at_70_pct": float(o.found["mode_points"][1][0]["energy_shed_kwh"]),
            }
            for o in mode_runs
        }
        best = best_controller_mode(ranking)
        if best == head.cfg.controller_mode:
            say(f"best controller mode: {best}, the paper's; its studies are the headline's")
            return
        c = next(o for o in mode_runs if o.cfg.controller_mode == best)
        parts = {
            "group": sweeps.grouping_tasks(blocks, c.base, v.n_groups),
            "sw": sweeps.switching_tasks(blocks, c.base, v.c_sw_eur),
            "fc70": sweeps.forecast_tasks(v.forecast_blocks, c.base, STUDY_PENETRATION, v.forecast_seeds),
        }
        best_studies.update(mode=best, n={key: len(part) for key, part in parts.items()})
        tasks = [t for part in parts.values() for t in part]
        say(f"best controller mode: {best}; {len(tasks)} runs of its grouping, switching and Table II")
        queue.add(tasks, PRIORITY_AFTER_SEARCH, collect("best_mode"))

    def start(c: _ConfigRun, bf: dict[str, Any] | None) -> None:
        c.p_min = p_min_entry(bf, st.p_min_kw)
        mode = c.cfg.controller_mode
        how = "given" if st.p_min_kw is not None else f"derived, quantile {c.p_min['quantile']:g}"
        c.base["p_min_kw"] = c.p_min["p_min_kw"]
        if mode != "transformer":
            c.base.update(mode_limits(mode, c.p_min, bf, st))
            c.p_min["controller_mode_limits"] = {
                key: c.base[key] for key in ("p_min_kw", "p_min_head_kw") if key in c.base
            }
        say(f"[{c.cfg.name}] p_min = {c.p_min['p_min_kw']:g} kW ({how}); DR search starts")
        c.searches["dr"] = scan_refine(
            sweeps.DR_CRITERIA,
            c.cfg.scan_start(c.dachcz_pct / 100.0),
            c.cfg.scan_step,
            hi,
            dict(c.cfg.resolution),
            k,
            c.cfg.margin_steps,
        )
        if c.cfg.headline and not st.table1_only:
            queue_independent(c)
        search_round(c, "dr", next(c.searches["dr"]))

    def start_load_correlation(c: _ConfigRun) -> None:
        """The load-correlation search: it needs no backflow limit (no DR, no guard), so it starts at once."""
        c.searches["load_correlation"] = k_section(0.0, hi, c.cfg.lc_resolution, k)
        search_round(c, "load_correlation", next(c.searches["load_correlation"]))

    independent: dict[str, list] = {}

    def queue_independent(c: _ConfigRun) -> None:
        independent["loss"] = sweeps.losses_tasks(blocks, c.base, v.loss_penetrations_pct)
        independent["group"] = sweeps.grouping_tasks(blocks, c.base, v.n_groups)
        independent["sw"] = sweeps.switching_tasks(blocks, c.base, v.c_sw_eur)
        independent["fc70"] = sweeps.forecast_tasks(
            v.forecast_blocks, c.base, STUDY_PENETRATION, v.forecast_seeds
        )
        tasks = [t for part in independent.values() for t in part]
        say(f"{len(tasks)} independent runs queued ({c.cfg.name}, p_min = {c.base['p_min_kw']:g} kW)")
        queue.add(tasks, PRIORITY_SWEEP, collect("independent"))
        if st.forecast_uncertainty:
            tasks = sweeps.uncertainty_tasks(
                uncertainty_blocks, c.base, STUDY_PENETRATION, v.uncertainty_seeds
            )
            say(f"forecast uncertainty at 70 %: {len(tasks)} tasks")
            queue.add(tasks, PRIORITY_SWEEP, collect("fu70"))

    mode_runs = [c for c in runs.values() if c.cfg.headline or c.cfg.controller_mode != "transformer"]
    say(f"{len(runs)} configuration(s): " + "; ".join(runs))
    for c in runs.values():
        if st.p_min_kw is not None and c.cfg.controller_mode != "feeder_heads":
            start(c, None)
        else:
            task = sweeps.backflow_limit_task(v.backflow_blocks, c.base, st.p_min_quantile)
            say(f"[{c.cfg.name}] backflow limit: deriving p_min")

            def backflow_done(outs: list[dict[str, Any]], c: _ConfigRun = c) -> None:
                start(c, outs[0])

            queue.add([task], c.priority, backflow_done)
        if c.cfg.controller_mode == "transformer":
            start_load_correlation(c)
    queue.run()

    # ------------------------------------------------------------------------------ numbers
    def lc_of(c: _ConfigRun) -> _ConfigRun:
        """The run whose load-correlation search a configuration shares (the controller plays no part)."""
        if "load_correlation" in c.found:
            return c
        return next(
            o
            for o in runs.values()
            if "load_correlation" in o.found
            and o.cfg.pv_minute_model == c.cfg.pv_minute_model
            and flex_key(o.cfg.flexible_energy_kwh_per_day) == flex_key(c.cfg.flexible_energy_kwh_per_day)
        )

    entries = {
        name: table1_entry(
            c.cfg,
            c.dachcz_pct,
            float(dachcz.kwp_per_household),
            lc_of(c).found["load_correlation"],
            lc_of(c).rows["load_correlation"],
            c.found["dr"],
            c.rows["dr"],
            c.p_min or {},
            cf,
            c.consumption,
        )
        for name, c in runs.items()
    }
    top = entries[head.cfg.name]
    p_dr = head.found["dr"].value("dr")
    modes = {
        c.cfg.controller_mode: controller_mode_entry(
            entries[name], c.found["mode_points"][0], c.found["mode_points"][1], limit
        )
        for name, c in runs.items()
        if c.cfg.headline or c.cfg.controller_mode != "transformer"
    }
    best_mode = best_controller_mode(modes)
    common = {
        "variant": v.name,
        "pv_minute_model": head.cfg.pv_minute_model,
        "flexible_energy_kwh_per_day": head.cfg.flexible_energy_kwh_per_day,
        "curtailment_limit_pct": limit,
        "hosting_capacity_pct": top["hosting_capacity_pct"],
        "kwp_per_household": top["kwp_per_household"],
        "dr_shed_pct_at_hosting_capacity": top["dr_shed_pct_at_hosting_capacity"],
        "dr_shed_kwh_at_hosting_capacity": top["dr_shed_kwh_at_hosting_capacity"],
        "dr_at_hosting_capacity": top["dr_at_hosting_capacity"],
        "hosting_search": top["hosting_search"],
        "controller_modes": modes,
        "best_controller_mode": best_mode,
    }
    settings_common = {
        "variant": v.to_dict(),
        "pv_minute_model": head.cfg.pv_minute_model,
        "deadline_s": st.deadline_s,
        "solver_mip_max_nodes": st.solver_mip_max_nodes,
        "p_min_kw": float(head.base["p_min_kw"]),
        "p_min_override_kw": st.p_min_kw,
        "p_min_quantile": st.p_min_quantile,
        "p_max_kw": st.p_max_kw,
        "data_seed": st.data_seed,
        "curtailment_limit_pct": limit,
        "zero_shed_kwh": sweeps.ZERO_SHED_KWH,
        "flexible_energy_kwh_per_day": head.cfg.flexible_energy_kwh_per_day,
        "controller_modes": list(controller_modes(st, v)),
        "configurations": [c.cfg.to_dict() for c in runs.values()],
        "search_points_per_round": k,
        "search_days_simulated": int(sum(n_ for _, n_ in v.search_blocks)),
        "backflow_days_simulated": int(sum(n_ for _, n_ in v.backflow_blocks)),
        "user_files": st.user_files.describe() if st.user_files is not None else None,
        "closed_loop": dict(st.closed_loop),
    }
    data_common = {
        "kept_days": int(year.n_days),
        "pv_capacity_factor": cf,
        "consumption_kwh_per_household_year": head.consumption,
        "passive_peak_kw": float(np.max(year.p_load_kw.sum(axis=1))),
        "dachcz_kwp_per_bus": float(dachcz.kwp_per_pv_bus),
        "households_with_ewh": households_with_ewh,
    }
    run_info = {
        "wall_seconds": time.perf_counter() - t0,
        "tasks_run": runner.n_run,
        "tasks_cached": runner.n_cached,
        "search_rounds": {name: dict(c.rounds) for name, c in runs.items()},
    }
    if st.table1_only:
        return common | {
            "p_min_kw": {head.cfg.pv_minute_model: top["p_min_kw"]},
            "settings": settings_common | {"feeder_file": st.feeder_file, "feeder": feeder.name},
            "data": data_common,
            "controller_answers": controller_answers(every),
            "run": run_info,
        }
    n = {key: len(part) for key, part in independent.items()}
    ind = got["independent"]
    loss_r = ind[: n["loss"]]
    group_r = ind[n["loss"] : n["loss"] + n["group"]]
    sw_r = ind[n["loss"] + n["group"] : n["loss"] + n["group"] + n["sw"]]
    fc70_r = ind[n["loss"] + n["group"] + n["sw"] :]
    fc_dr_r = got.get("fc_dr", [])

    loss_rows = sweeps.losses_rows(v.loss_penetrations_pct, loss_r)
    fc70 = sweeps.forecast_rows(STUDY_PENETRATION, v.forecast_seeds, fc70_r)
    fc_dr = sweeps.forecast_rows(p_dr, v.forecast_seeds_at_dr, fc_dr_r) if fc_dr_r else None
    zero = [r for r in loss_rows if r["penetration_pct"] == 0.0]
    no_dr = sw_r[-1]

    per_pen = [fc70] + ([fc_dr] if fc_dr is not None else [])
    uncertainty: dict[str, Any] = {"status": "not run (pvdr reproduce --forecast-uncertainty)"}
    if st.forecast_uncertainty:
        by_pen = {"70": sweeps.uncertainty_rows(v.uncertainty_seeds, got["fu70"])}
        pens = {"70": 100.0 * STUDY_PENETRATION}
        if got.get("fu_dr"):
            by_pen["hosting_capacity"] = sweeps.uncertainty_rows(v.uncertainty_seeds, got["fu_dr"])
            pens["hosting_capacity"] = 100.0 * p_dr
        uncertainty = sweeps.forecast_uncertainty_entry(by_pen, pens) | {
            "days_simulated": int(sum(n_ for _, n_ in uncertainty_blocks)),
            "blocks": [list(b) for b in uncertainty_blocks],
        }

    paper_mode = {name: e for name, e in entries.items() if runs[name].cfg.controller_mode == "transformer"}
    by_model = {
        e["pv_minute_model"]: e
        for e in paper_mode.values()
        if flex_key(e["flexible_energy_kwh_per_day"]) == flex_key(head.cfg.flexible_energy_kwh_per_day)
    }
    by_flex = {
        flex_key(e["flexible_energy_kwh_per_day"]): e
        for e in paper_mode.values()
        if e["pv_minute_model"] == head.cfg.pv_minute_model
    }
    shed_free = [r["penetration_pct"] for r in loss_rows if r["energy_shed_kwh"] <= sweeps.ZERO_SHED_KWH]
    return common | {
        "p_min_kw": {model: e["p_min_kw"] for model, e in by_model.items()},
        "sensitivity": {"pv_minute_model": by_model, "flexible_energy_kwh_per_day": by_flex},
        "best_controller_mode_studies": best_mode_entry(
            best_studies, got.get("best_mode"), v, best_mode, head.cfg.controller_mode
        ),
        "losses": loss_rows,
        "losses_pct_at_zero_pv": float(zero[0]["losses_pct"]) if zero else float("nan"),
        "min_loss_penetration_pct": sweeps.min_loss_penetration_pct(loss_rows),
        "dr_sheds_above_pct": max(shed_free) if shed_free else 0.0,
        "no_dr_switches_per_ewh_per_day": float(no_dr["switches_per_ewh_per_day"]),
        "no_dr_switches_commanded_per_ewh_per_day": float(no_dr["switches_commanded_per_ewh_per_day"]),
        "no_dr_at_70pct": {
            k2: no_dr[k2] for k2 in ("energy_shed_kwh", "total_cost_eur", "violation_minutes")
        },
        "grouping": sweeps.grouping_rows(v.n_groups, group_r),
        "switching_penalty": sweeps.switching_rows(v.c_sw_eur, sw_r),
        "mpc_vs_perfect": table2_entry("mpc", per_pen),
        "day_ahead_vs_perfect": table2_entry("day_ahead", per_pen),
        "forecast_uncertainty": uncertainty,
        "settings": settings_common
        | {
            "pv_minute_models": list(by_model),
            "sensitivity": st.sensitivity,
            "best_mode_studies": best_mode_studies(st, v),
            "forecast_uncertainty": st.forecast_uncertainty,
            "days_simulated": int(sum(n_ for _, n_ in blocks)),
            "forecast_days_simulated": int(sum(n_ for _, n_ in v.forecast_blocks)),
            "study_penetration_pct": 100.0 * STUDY_PENETRATION,
            "c_shed_eur_per_kwh": 0.342,
            "one_heater_step_shed_cost_eur": 0.342 * 4.5 / 6.0,
        },
        "data": data_common,
        "controller_answers": controller_answers(every),
        "paper": PAPER,
        "run": run_info | {"wall_seconds": time.perf_counter() - t0},
    }
