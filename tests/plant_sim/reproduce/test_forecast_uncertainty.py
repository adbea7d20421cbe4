"""The forecast-uncertainty comparison of the reproduction: its tasks, rows, results entry and report."""

from __future__ import annotations

import pytest

from plant_sim.reproduce import sweeps
from plant_sim.reproduce.report import uncertainty_section

BLOCKS = ((10, 2),)
BASE = {"p_min_kw": -86.0, "p_max_kw": 220.0, "seed": 0}


def test_the_tasks_cover_every_seed_demand_and_mode_beside_perfect():
    tasks = sweeps.uncertainty_tasks(BLOCKS, BASE, 0.7, (0, 1, 2))
    per = 1 + len(sweeps.UNCERTAINTY_RUNS)
    assert len(tasks) == 3 * len(sweeps.DEMANDS) * per
    first = [dict(t.scenario) for t in tasks[:per]]
    assert first[0]["mode"] == "perfect" and first[0]["draw_forecast"] == "oracle"
    got = [(f["mode"], f.get("uncertainty", "deterministic"), f.get("pv_shed_mode")) for f in first[1:]]
    assert got == list(sweeps.UNCERTAINTY_RUNS.values())
    assert dict(tasks[per - 1].scenario)["pv_shed_mode"] == "realtime"  # the ablation names its shed
    assert {dict(t.scenario)["seed"] for t in tasks} == {0, 1, 2}
    assert dict(tasks[per].scenario)["draw_forecast"] == "learned"
    assert len(set(tasks)) == len(tasks)  # every run distinct


def _result(shed: float, cost: float, forced: int = 0) -> dict:
    return {
        "energy_shed_kwh": shed,
        "total_cost_eur": cost,
        "forced_on_minutes": forced,
        "switches_per_ewh_per_day": 4.0,
        "unmet_hot_water_kwh": 0.0,
        "solve_seconds": 2.4,
        "control_hours": 24,
    }


def _synthetic(seeds):
    """Perfect sheds 100 kWh at 50 EUR; mode m sheds 100 + 10 (m + 1) + seed kWh at 50 + m EUR."""
    out = []
    for s in seeds:
        for _ in sweeps.DEMANDS:
            out.append(_result(100.0, 50.0))
            for m in range(len(sweeps.UNCERTAINTY_RUNS)):
                out.append(_result(100.0 + 10.0 * (m + 1) + s, 50.0 + m, forced=m))
    return out


def test_rows_are_the_seed_mean_and_spread_of_the_increase_over_perfect():
    seeds = (0, 1, 2)
    rows = sweeps.uncertainty_rows(seeds, _synthetic(seeds))
    for m, name in enumerate(sweeps.UNCERTAINTY_RUNS):
        for demand in ("known", "learned"):
            e = rows[name][demand]
            assert e["energy_shed_increase_pct"]["mean"] == pytest.approx(10.0 * (m + 1) + 1.0)
            assert e["energy_shed_increase_pct"]["std"] == pytest.approx(1.0)
            assert e["total_cost_increase_pct"]["mean"] == pytest.approx(2.0 * m)
            assert e["comfort_override_minutes"] == m
            assert e["solve_seconds_per_request"] == pytest.approx(0.1)
    entry = sweeps.forecast_uncertainty_entry(
        {"70": rows, "hosting_capacity": rows}, {"70": 70.0, "hosting_capacity": 45.5}
    )
    assert set(entry) == {*sweeps.UNCERTAINTY_RUNS, "penetration_pct", "target_70"}
    assert set(entry["scenario_mpc"]) == {"70", "hosting_capacity"}
    assert set(entry["robust_mpc"]["70"]) == {"known", "learned"}


def test_the_report_section_lists_every_mode_or_says_it_did_not_run():
    paper = {"mpc_vs_perfect": {"energy_shed_increase_pct": 4.17, "total_cost_increase_pct": 1.07}}
    assert "Not run" in "\n".join(uncertainty_section({"forecast_uncertainty": {"status": "not run"}}, paper))
    seeds = (0, 1)
    rows = sweeps.uncertainty_rows(seeds, _synthetic(seeds))
    entry = sweeps.forecast_uncertainty_entry({"70": rows}, {"70": 70.0}) | {
        "days_simulated": 7,
        "blocks": [[1, 7]],
    }
    text = "\n".join(uncertainty_section({"forecast_uncertainty": entry}, paper))
    for label in ("day-ahead", "scenario MPC", "chance-constrained MPC", "robust MPC", "learned"):
        assert label in text
    assert "+4.17 %" in text and text.count("| 70.00 % |") == 2 * len(sweeps.UNCERTAINTY_RUNS)


def _rows(shed_cost: dict[str, tuple[float, float]]) -> dict:
    """Rows of :func:`sweeps.uncertainty_rows` with the given mean (shed, cost) increase per mode [%]."""
    return {
        name: {
            d: {
                "energy_shed_increase_pct": {"mean": shed_cost[name][0]},
                "total_cost_increase_pct": {"mean": shed_cost[name][1]},
            }
            for d in sweeps.DEMANDS
        }
        for name in shed_cost
    }


def test_the_target_takes_the_least_shed_among_the_modes_that_cost_no_more_than_mpc():
    base = {"mpc": (4.0, 2.0), "day_ahead": (1.0, 0.5), "mpc_realtime_shed": (0.0, 0.0)}
    # robust sheds least but costs more than MPC; chance halves MPC's shed at a cost equal to MPC's
    rows = _rows(base | {"scenario_mpc": (3.0, 1.0), "chance_mpc": (2.0, 2.0), "robust_mpc": (1.0, 2.5)})
    t = sweeps.uncertainty_target(rows, "learned")
    assert t["best_mode"] == "chance_mpc" and t["met"]
    assert t["best_energy_shed_increase_pct"] == 2.0 and t["mpc_energy_shed_increase_pct"] == 4.0
    # more than half of MPC's shed increase: missed (day-ahead and the ablation are not candidates)
    rows = _rows(base | {"scenario_mpc": (2.1, 1.0), "chance_mpc": (3.0, 2.0), "robust_mpc": (1.0, 2.5)})
    t = sweeps.uncertainty_target(rows, "known")
    assert t["best_mode"] == "scenario_mpc" and not t["met"]
    # none costs no more than MPC
    rows = _rows(base | {"scenario_mpc": (0.0, 2.1), "chance_mpc": (0.0, 3.0), "robust_mpc": (0.0, 2.5)})
    t = sweeps.uncertainty_target(rows, "known")
    assert t["best_mode"] is None and not t["met"]
    text = "\n".join(
        uncertainty_section(
            {"forecast_uncertainty": {"target_70": {"known": t}, "penetration_pct": {}, "mpc": {"70": {
                "known": {"seeds": [0]}}}, "days_simulated": 7, "blocks": []}},
            {"mpc_vs_perfect": {"energy_shed_increase_pct": 4.17, "total_cost_increase_pct": 1.07}},
        )
    )  # fmt: skip
    assert "**missed**, no uncertainty-aware mode costs no more than MPC (MPC +4.00 % / +2.00 %)" in text
