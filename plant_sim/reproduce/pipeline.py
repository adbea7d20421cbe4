"""The whole reproduction: which tasks run in which round, and every number of ``results.json``.

Every independent run (losses, grouping, switching penalty, Table II at 70 %) and the first ``k`` points
(``k`` = workers) of both hosting-capacity searches go into one :class:`~plant_sim.reproduce.queue.TaskQueue`.
The searches are generators (:func:`plant_sim.reproduce.hosting.k_section`): as soon as a search round's
points are answered its next round is queued, ahead of the sweeps; when the DR search ends, Table II at
the DR hosting capacity is queued (next in line). So no worker waits for a round while work is left.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from plant_sim.dachcz import dachcz_hosting_capacity, kwp_per_household_at_penetration, penetration
from plant_sim.ewh import EwhParams
from plant_sim.reproduce import sweeps
from plant_sim.reproduce.cache import CachedRunner
from plant_sim.reproduce.hosting import SearchResult, k_section
from plant_sim.reproduce.queue import TaskQueue
from plant_sim.reproduce.scenarios import REFERENCE_P_MIN_KW, STUDY_PENETRATION, Variant, make_variant

#: Queue priorities (lower runs first): the searches' chains, the runs that wait for a search, the sweeps.
PRIORITY_SEARCH, PRIORITY_AFTER_SEARCH, PRIORITY_SWEEP = 0, 1, 2

#: The paper's numbers (SPEC §6), for the report's "paper" column.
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
}


@dataclass(frozen=True)
class Settings:
    """Inputs of a reproduction besides the variant.

    Attributes
    ----------
    p_min_kw, p_max_kw : transformer limits [kW] (``p_min_kw`` derived by ``pvdr feeder-report``).
    data_seed : seed of the reference year's disaggregation [-].
    shed_tolerance_kwh : PV shed allowed at the DR hosting capacity [kWh].
    k : penetrations per search round (default: the engine's workers) [-].
    """

    p_min_kw: float = REFERENCE_P_MIN_KW
    p_max_kw: float = 220.0
    data_seed: int = 0
    shed_tolerance_kwh: float = 0.0
    k: int | None = None


def controller_answers(results: list[dict[str, object]]) -> dict[str, object]:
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


def _drive(searches: dict[str, object], pending: dict[str, list[float]], outcomes: dict[str, list[bool]]):
    """Advance every search by one round; returns the finished ones' results."""
    finished: dict[str, SearchResult] = {}
    for name in list(pending):
        try:
            pending[name] = searches[name].send(outcomes[name])
        except StopIteration as stop:
            finished[name] = stop.value
            del pending[name]
    return finished


def reproduce(
    variant_name: str,
    runner: CachedRunner,
    settings: Settings | None = None,
    say: Callable[[str], None] | None = None,
) -> dict[str, object]:
    """Run the reproduction and return the content of ``results.json`` (figures are drawn by report).

    Parameters
    ----------
    variant_name : ``full``, ``quick`` or ``smoke``.
    runner : runs batches of tasks on an engine through the cache.
    settings : limits, seeds and tolerances.
    say : called with a short message at each round (the CLI prints it).
    """
    from plant_sim.feeder_io import load_reference_feeder
    from plant_sim.reference_data import load_reference_year

    t0 = time.perf_counter()
    say = say or (lambda _m: None)
    st = settings or Settings()
    year = load_reference_year(seed=st.data_seed)
    feeder = load_reference_feeder()
    v: Variant = make_variant(variant_name, year.day_start, year.pv_p_kw_per_kwp)
    blocks = v.blocks
    base: dict[str, object] = {"p_min_kw": st.p_min_kw, "p_max_kw": st.p_max_kw, "seed": 0}
    k = st.k or max(1, int(getattr(runner.engine, "n_workers", 1)))
    cf = year.capacity_factor
    cons = year.passive_kwh_per_household_year + 365.0 * float(EwhParams().demand_kwh_per_household_day)

    def kwp_hh(pen_pct: float) -> float:
        return kwp_per_household_at_penetration(pen_pct / 100.0, cf, cons)

    dachcz = dachcz_hosting_capacity(feeder)
    dachcz_pct = 100.0 * penetration(dachcz.kwp_per_household, cf, cons)

    # The independent runs (queued with the searches below).
    loss_t = sweeps.losses_tasks(blocks, base, v.loss_penetrations_pct)
    group_t = sweeps.grouping_tasks(blocks, base, v.n_groups)
    sw_t = sweeps.switching_tasks(blocks, base, v.c_sw_eur)
    fc70_t = sweeps.forecast_tasks(v.forecast_blocks, base, STUDY_PENETRATION, v.forecast_seeds)
    independent = loss_t + group_t + sw_t + fc70_t

    hi = v.search_hi_pct / 100.0
    res = v.resolution_pct / 100.0
    searches = {"load_correlation": k_section(0.0, hi, res, k), "dr": k_section(0.0, hi, res, k)}
    make = {
        "load_correlation": lambda p: sweeps.load_correlation_task(v.search_blocks, base, p),
        "dr": lambda p: sweeps.dr_task(v.search_blocks, base, p),
    }
    passes = {
        "load_correlation": sweeps.load_correlation_passes,
        "dr": lambda r: sweeps.dr_passes(r, st.shed_tolerance_kwh),
    }
    search_runs: dict[str, list[dict[str, object]]] = {"load_correlation": [], "dr": []}
    search_rounds = {"load_correlation": 0, "dr": 0}
    found: dict[str, SearchResult] = {}
    got: dict[str, list[dict[str, object]]] = {}
    every: list[dict[str, object]] = []
    queue = TaskQueue(runner)

    def collect(name: str) -> Callable[[list[dict[str, object]]], None]:
        def done(out: list[dict[str, object]]) -> None:
            got[name] = out
            every.extend(out)

        return done

    def search_round(name: str, points: list[float]) -> None:
        search_rounds[name] += 1
        pts = ", ".join(f"{100 * p:.2f}" for p in points)
        say(f"{name} search, round {search_rounds[name]}: {pts} %")
        queue.add(
            [make[name](p) for p in points],
            PRIORITY_SEARCH,
            lambda outs: search_answered(name, points, outs),
        )

    def search_answered(name: str, points: list[float], outs: list[dict[str, object]]) -> None:
        every.extend(outs)
        for p, r in zip(points, outs, strict=True):
            search_runs[name].append(
                {
                    "penetration_pct": 100.0 * p,
                    "passed": bool(passes[name](r)),
                    "violation_minutes": int(r["violation_minutes"]),
                    "energy_shed_kwh": float(r.get("energy_shed_kwh", 0.0)),
                    "max_voltage_rise_pu": float(r["max_voltage_rise_pu"]),
                }
            )
        try:
            nxt = searches[name].send([passes[name](r) for r in outs])
        except StopIteration as stop:
            found[name] = stop.value
            say(f"{name} search done: {100 * stop.value.value:.2f} %")
            if name == "dr" and stop.value.value > 0:
                # Table II at the DR hosting capacity, as soon as it is known
                tasks = sweeps.forecast_tasks(v.forecast_blocks, base, stop.value.value, v.forecast_seeds)
                say(f"Table II at the DR hosting capacity: {len(tasks)} tasks")
                queue.add(tasks, PRIORITY_AFTER_SEARCH, collect("fc_dr"))
            return
        search_round(name, nxt)

    say(f"{len(independent)} independent runs queued, searches start")
    queue.add(independent, PRIORITY_SWEEP, collect("independent"))
    for name, gen in searches.items():
        search_round(name, next(gen))
    queue.run()

    independent_results = got["independent"]
    n_l, n_g, n_s = len(loss_t), len(group_t), len(sw_t)
    loss_r = independent_results[:n_l]
    group_r = independent_results[n_l : n_l + n_g]
    sw_r = independent_results[n_l + n_g : n_l + n_g + n_s]
    fc70_r = independent_results[n_l + n_g + n_s :]

    hc_pct = {
        "dachcz": dachcz_pct,
        "load_correlation": 100.0 * found["load_correlation"].value,
        "dr": 100.0 * found["dr"].value,
    }
    p_dr = found["dr"].value
    fc_dr_r = got.get("fc_dr", [])

    loss_rows = sweeps.losses_rows(v.loss_penetrations_pct, loss_r)
    fc70 = sweeps.forecast_rows(STUDY_PENETRATION, v.forecast_seeds, fc70_r)
    fc_dr = sweeps.forecast_rows(p_dr, v.forecast_seeds, fc_dr_r) if fc_dr_r else None
    zero = [r for r in loss_rows if r["penetration_pct"] == 0.0]
    no_dr = sw_r[-1]

    def table2(mode: str) -> dict[str, object]:
        return {
            "energy_shed_increase_pct": fc70[mode]["energy_shed_increase_pct"],
            "total_cost_increase_pct": fc70[mode]["total_cost_increase_pct"],
            "at_penetration_pct": 100.0 * STUDY_PENETRATION,
            "per_penetration": [fc70] + ([fc_dr] if fc_dr is not None else []),
        }

    shed_free = [r["penetration_pct"] for r in loss_rows if r["energy_shed_kwh"] <= 1e-6]
    return {
        "variant": v.name,
        "hosting_capacity_pct": hc_pct,
        "kwp_per_household": {
            "dachcz": float(dachcz.kwp_per_household),
            "load_correlation": kwp_hh(hc_pct["load_correlation"]),
            "dr": kwp_hh(hc_pct["dr"]),
        },
        "hosting_search": {
            name: {**found[name].to_dict(), "runs": search_runs[name]} for name in ("load_correlation", "dr")
        },
        "losses": loss_rows,
        "losses_pct_at_zero_pv": float(zero[0]["losses_pct"]) if zero else float("nan"),
        "min_loss_penetration_pct": sweeps.min_loss_penetration_pct(loss_rows),
        "dr_sheds_above_pct": max(shed_free) if shed_free else 0.0,
        "no_dr_switches_per_ewh_per_day": float(no_dr["switches_per_ewh_per_day"]),
        "no_dr_at_70pct": {
            k2: no_dr[k2] for k2 in ("energy_shed_kwh", "total_cost_eur", "violation_minutes")
        },
        "grouping": sweeps.grouping_rows(v.n_groups, group_r),
        "switching_penalty": sweeps.switching_rows(v.c_sw_eur, sw_r),
        "mpc_vs_perfect": table2("mpc"),
        "day_ahead_vs_perfect": table2("day_ahead"),
        "settings": {
            "variant": v.to_dict(),
            "p_min_kw": st.p_min_kw,
            "p_max_kw": st.p_max_kw,
            "data_seed": st.data_seed,
            "shed_tolerance_kwh": st.shed_tolerance_kwh,
            "search_points_per_round": k,
            "days_simulated": int(sum(n for _, n in blocks)),
            "search_days_simulated": int(sum(n for _, n in v.search_blocks)),
            "forecast_days_simulated": int(sum(n for _, n in v.forecast_blocks)),
            "study_penetration_pct": 100.0 * STUDY_PENETRATION,
            "c_shed_eur_per_kwh": 0.342,
            "one_heater_step_shed_cost_eur": 0.342 * 4.5 / 6.0,
        },
        "data": {
            "kept_days": int(year.n_days),
            "pv_capacity_factor": cf,
            "consumption_kwh_per_household_year": cons,
            "passive_peak_kw": float(np.max(year.p_load_kw.sum(axis=1))),
            "dachcz_kwp_per_bus": float(dachcz.kwp_per_pv_bus),
        },
        "controller_answers": controller_answers(every),
        "paper": PAPER,
        "run": {
            "wall_seconds": time.perf_counter() - t0,
            "tasks_run": runner.n_run,
            "tasks_cached": runner.n_cached,
            "search_rounds": search_rounds,
        },
    }
