"""Hosting-capacity searches and criteria: the non-monotone scan-and-refine search, the DR definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant_sim.reproduce import sweeps
from plant_sim.reproduce.hosting import (
    criterion_bracket,
    drive,
    k_section,
    passes_above_failure,
    scan_grid,
    scan_refine,
)

DACHCZ = 0.285714


def _run(fn, criteria=("a",), start=DACHCZ, step=0.02, hi=1.0, resolution=0.005, k=2, margin=1):
    """Drive a scan_refine search with ``fn(p) -> {criterion: passed}``; also returns every batch."""
    batches = []

    def evaluate(points):
        batches.append(list(points))
        assert points == sorted(points)
        return [fn(p) for p in points]

    res = drive(scan_refine(criteria, start, step, hi, resolution, k, margin), evaluate)
    return res, batches


def _windowed(p):
    """Passes up to 40 %, fails from 40 to 44 %, passes 44-45 %, fails above."""
    pct = 100.0 * p
    return {"a": pct <= 40.0 + 1e-9 or 44.0 - 1e-9 <= pct <= 45.0 + 1e-9}


@pytest.mark.parametrize("k", [1, 2, 3])
def test_non_monotone_outcome_reports_the_pass_below_the_first_failure_and_flags_it(k):
    res, batches = _run(_windowed, step=0.02, resolution=0.005, k=k)
    a = res.criteria["a"]
    assert a.value == pytest.approx(0.40)  # every point in (40, 42] fails: the value is 40 at 0.5 points
    assert a.hi - a.value <= 0.005 + 1e-9
    assert a.non_monotone and res.non_monotone
    assert 0.44 in a.passes_above_failure  # the scan's margin reached the pass at 44 %
    assert all(0.44 - 1e-9 <= p <= 0.45 + 1e-9 for p in a.passes_above_failure)
    # every evaluated point is listed once, with its outcome
    points = [p for p, _ in res.history]
    assert sorted(points) == sorted(p for b in batches for p in b) and len(set(points)) == len(points)
    assert all(ok == _windowed(p) for p, ok in res.history)
    assert all(len(b) <= k for b in batches[: res.scan_rounds])
    d = res.to_dict()
    assert d["non_monotone"] is True
    assert d["criteria"]["a"]["non_monotone"] is True
    assert d["criteria"]["a"]["value_pct"] == pytest.approx(40.0)
    assert 44.0 in [pytest.approx(x) for x in d["criteria"]["a"]["passes_above_failure_pct"]]
    assert len(d["history"]) == len(points)


@pytest.mark.parametrize("k", [1, 2, 4])
@pytest.mark.parametrize("threshold", [0.2900, 0.3436, 0.4711, 0.5278, 0.9])
def test_monotone_outcome_gives_the_threshold_within_the_resolution(k, threshold):
    res, _ = _run(lambda p: {"a": p <= threshold}, step=0.025, resolution=0.005, k=k)
    a = res.criteria["a"]
    assert a.value <= threshold < a.hi
    assert a.hi - a.value <= 0.005 + 1e-9
    assert not a.non_monotone and not a.capped and not res.non_monotone


def test_a_criterion_failing_at_the_start_steps_down_below_it():
    res, batches = _run(lambda p: {"a": p <= 0.2013}, step=0.025, resolution=0.005, k=2)
    a = res.criteria["a"]
    assert a.value <= 0.2013 < a.hi and a.hi - a.value <= 0.005 + 1e-9
    assert batches[0][0] == pytest.approx(DACHCZ)
    assert min(p for p, _ in res.history) > 0  # zero PV passes by definition, never evaluated


def test_several_criteria_share_the_points():
    def fn(p):
        return {"x": p <= 0.42, "y": p <= 0.35, "z": p <= 0.31}

    res, _ = _run(fn, criteria=("x", "y", "z"), step=0.025, resolution=0.005, k=2)
    for name, thr in (("x", 0.42), ("y", 0.35), ("z", 0.31)):
        b = res.criteria[name]
        assert b.value <= thr < b.hi and b.hi - b.value <= 0.005 + 1e-9
    points = [p for p, _ in res.history]
    assert len(points) == len(set(points))
    # the scan stops one step past the highest first failure (x fails first at 42.5 %)
    assert max(points) <= 0.425 + 0.025 * 2 + 1e-9


def test_past_the_first_criterion_the_scan_doubles_its_step_for_the_others():
    def fn(p):
        return {"a": p <= 0.41, "b": p <= 0.83, "c": True}

    res, batches = _run(
        fn, criteria=("a", "b", "c"), step=0.025, resolution={"a": 0.005, "b": 0.01, "c": 0.01}
    )
    scan = [p for b in batches[: res.scan_rounds] for p in b]
    assert scan[: scan.index(0.45) + 1] == [pytest.approx(x) for x in scan_grid(DACHCZ, 0.025, 0.45)]
    beyond = [p for p in scan if p > 0.45 + 1e-9]
    assert np.allclose(beyond, [0.5, 0.6, 0.8, 1.0])  # steps of 5, 10, 20, then the upper end
    assert res.criteria["c"].capped and res.value("c") == pytest.approx(1.0)
    b = res.criteria["b"]
    assert b.value <= 0.83 < b.hi and b.hi - b.value <= 0.01 + 1e-9
    a = res.criteria["a"]
    assert a.value <= 0.41 < a.hi and a.hi - a.value <= 0.005 + 1e-9
    assert res.to_dict()["criteria"]["b"]["resolution_pct"] == pytest.approx(1.0)
    assert len(res.history) < 30  # a linear scan to 100 % alone would take 30 points


def test_capped_when_nothing_fails_and_the_scan_covers_the_range():
    res, batches = _run(lambda p: {"a": True}, step=0.1, hi=0.8, resolution=0.005, k=2)
    a = res.criteria["a"]
    assert a.capped and a.value == pytest.approx(0.8) and math.isinf(a.hi)
    assert [p for b in batches for p in b] == [pytest.approx(x) for x in scan_grid(DACHCZ, 0.1, 0.8)]
    assert res.to_dict()["criteria"]["a"]["hi_pct"] is None


def test_scan_grid_is_aligned_to_the_step_and_ends_on_the_upper_end():
    assert np.allclose(scan_grid(0.2857, 0.025, 0.4), [0.2857, 0.3, 0.325, 0.35, 0.375, 0.4])
    assert np.allclose(scan_grid(0.299, 0.025, 0.36), [0.299, 0.325, 0.35, 0.36])  # 30 % is too close
    assert np.allclose(scan_grid(0.2857, 0.2, 0.8, align=False), [0.2857, 0.4857, 0.6857, 0.8])
    with pytest.raises(ValueError):
        scan_grid(0.5, 0.0, 1.0)


def test_criterion_bracket_and_passes_above_failure_are_pure():
    outcomes = {0.3: {"a": True}, 0.4: {"a": False}, 0.45: {"a": True}, 0.5: {"a": False}}
    b = criterion_bracket(outcomes, "a")
    assert (b.value, b.hi, b.passes_above_failure) == (0.3, 0.4, [0.45])
    assert criterion_bracket({0.3: {"a": False}}, "a", floor=0.0).value == 0.0
    assert passes_above_failure([(0.5, True), (0.3, True), (0.4, False)]) == [0.5]
    assert passes_above_failure([(0.3, True), (0.4, False)]) == []


def test_k_section_reports_a_pass_above_a_failure_in_its_first_round():
    def evaluate(points):
        if points == [0.5, 1.0]:
            return [False, True]  # 1.0 passes although 0.5 failed
        return [p <= 0.3 for p in points]

    res = drive(k_section(0.0, 1.0, 0.01, 2), evaluate)
    assert res.passes_above_failure == [1.0] and res.to_dict()["non_monotone"] is True
    assert res.lo <= 0.3 < res.hi


def test_scan_refine_checks_its_inputs():
    with pytest.raises(ValueError, match="distinct"):
        next(scan_refine(("a", "a"), 0.3, 0.02, 1.0, 0.005))
    with pytest.raises(ValueError, match="outcomes"):
        gen = scan_refine(("a",), 0.3, 0.02, 1.0, 0.005, k=2)
        next(gen)
        gen.send([{"a": True}])


# ------------------------------------------------------------------------------------------ criteria
def _old_dr_passes(result, shed_tolerance_kwh=0.0):
    """The DR criterion before the curtailment limit: no minute over 3 % and no shed beyond the tolerance."""
    return int(result["violation_minutes"]) == 0 and float(result["energy_shed_kwh"]) <= (
        shed_tolerance_kwh + 1e-6
    )


def _fabricated_results(n=400, seed=3):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        shed = float(rng.choice([0.0, 1e-7, 5e-7, 2e-6, 0.05, 10.0, 500.0, 3000.0]))
        out.append(
            {
                "violation_minutes": int(rng.choice([0, 0, 1, 10])),
                "energy_shed_kwh": shed,
                "pv_energy_kwh": float(rng.choice([50_000.0, 100_000.0])),
            }
        )
    return out


def test_dr_without_curtailment_equals_the_zero_shed_criterion():
    results = _fabricated_results()
    assert {sweeps.dr_without_curtailment_passes(r) for r in results} == {True, False}
    for r in results:
        assert sweeps.dr_without_curtailment_passes(r) == _old_dr_passes(r, 0.0)
        assert sweeps.dr_criteria(r, 3.0)["dr_without_curtailment"] == _old_dr_passes(r, 0.0)
        # a curtailment limit of 0 % is the same criterion
        assert sweeps.dr_passes(r, 0.0) == _old_dr_passes(r, 0.0)


def test_dr_criteria_on_the_curtailment_limit():
    def res(minutes, shed, pv=100_000.0):
        return {"violation_minutes": minutes, "energy_shed_kwh": shed, "pv_energy_kwh": pv}

    assert sweeps.dr_criteria(res(0, 2_900.0), 3.0) == {
        "dr": True,
        "dr_voltage_only": True,
        "dr_without_curtailment": False,
    }
    assert sweeps.dr_criteria(res(0, 3_100.0), 3.0)["dr"] is False
    assert sweeps.dr_criteria(res(0, 3_100.0), 3.0)["dr_voltage_only"] is True
    assert sweeps.dr_criteria(res(1, 0.0), 3.0) == dict.fromkeys(sweeps.DR_CRITERIA, False)
    assert sweeps.dr_criteria(res(0, 0.0), 3.0) == dict.fromkeys(sweeps.DR_CRITERIA, True)
    assert sweeps.shed_pct_of_available(res(0, 2_500.0)) == pytest.approx(2.5)
    assert sweeps.shed_pct_of_available(res(0, 0.0, pv=0.0)) == 0.0


def test_the_scan_with_the_dr_criteria_on_a_measured_like_outcome():
    """42 %: nothing over 3 %; 44 %: 10 minutes; 45 %: 4 minutes; the shed share grows with PV."""

    def result(p):
        pct = 100.0 * p
        minutes = 0 if pct <= 43.0 else (10 if pct < 44.5 else 4)
        shed_pct = max(0.0, (pct - 33.0) * 0.4)
        return {
            "violation_minutes": minutes,
            "energy_shed_kwh": shed_pct * 1000.0,
            "pv_energy_kwh": 100_000.0,
        }

    res, _ = _run(
        lambda p: sweeps.dr_criteria(result(p), 3.0),
        criteria=sweeps.DR_CRITERIA,
        step=0.025,
        resolution=0.005,
        k=2,
    )
    assert res.value("dr_voltage_only") <= 0.43 < res.criteria["dr_voltage_only"].hi
    assert res.value("dr") <= 0.405 < res.criteria["dr"].hi  # 3 % shed at 40.5 %
    assert res.value("dr_without_curtailment") <= 0.33 < res.criteria["dr_without_curtailment"].hi
    for b in res.criteria.values():
        assert b.hi - b.value <= 0.005 + 1e-9
