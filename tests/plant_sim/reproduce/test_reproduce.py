"""pvdr reproduce: the search, the cache, the engines and the smoke variant end to end."""

from __future__ import annotations

import functools
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from api.inprocess import direct_client
from plant_sim.reproduce.cache import CachedRunner, ResultCache
from plant_sim.reproduce.engine import SerialEngine
from plant_sim.reproduce.figures import FIGURES
from plant_sim.reproduce.hosting import k_section, search
from plant_sim.reproduce.queue import TaskQueue
from plant_sim.reproduce.runner import combine_summaries, run_task
from plant_sim.reproduce.scenarios import code_version, make_task, season_weeks, task_key

JUNE_20 = ((170, 1),)

#: run_task against the in-process service, as ``pvdr reproduce`` runs it (pickles to Dask workers).
_run = functools.partial(run_task, client_factory=direct_client)


# ------------------------------------------------------------------------------------------- search
@pytest.mark.parametrize("k", [1, 2, 3, 5])
@pytest.mark.parametrize("threshold", [0.0001, 0.2857, 0.3997, 0.5278, 0.9999])
def test_k_section_brackets_a_known_threshold(k, threshold):
    calls = []

    def passes(points):
        calls.append(len(points))
        assert len(points) <= k
        return [p <= threshold for p in points]

    res = search(passes, 0.0, 1.0, 0.005, k)
    assert not res.capped
    assert res.lo <= threshold < res.hi
    assert res.hi - res.lo <= 0.005
    assert res.value == res.lo
    assert res.rounds == len(calls)
    # every point passed exactly when it is below the threshold, and the bracket ends are evaluated points
    assert all(ok == (p <= threshold) for p, ok in res.history)
    assert res.hi in [p for p, _ in res.history]


def test_more_points_per_round_means_fewer_rounds():
    rounds = [search(lambda ps: [p <= 0.37 for p in ps], 0.0, 1.0, 0.005, k).rounds for k in (1, 2, 4)]
    assert rounds[0] > rounds[1] > rounds[2]


def test_search_capped_when_the_upper_end_passes():
    res = search(lambda ps: [True] * len(ps), 0.0, 0.8, 0.005, 2)
    assert res.capped and res.value == pytest.approx(0.8) and math.isinf(res.hi) and res.rounds == 1


def test_k_section_checks_outcomes():
    gen = k_section(0.0, 1.0, 0.01, 2)
    assert next(gen) == [0.5, 1.0]
    with pytest.raises(ValueError, match="outcomes"):
        gen.send([True])
    with pytest.raises(ValueError):
        next(k_section(1.0, 0.0, 0.01, 2))


# -------------------------------------------------------------------------------------------- tasks
def test_task_key_depends_on_content_and_code():
    a = make_task("loop", JUNE_20, mode="perfect", penetration=0.5)
    b = make_task("loop", JUNE_20, penetration=0.5000000001, mode="perfect")
    c = make_task("loop", JUNE_20, mode="perfect", penetration=0.51)
    assert a == b and task_key(a, "v1") == task_key(b, "v1")
    assert task_key(a, "v1") != task_key(c, "v1")
    assert task_key(a, "v1") != task_key(a, "v2")
    with pytest.raises(ValueError, match="unknown"):
        make_task("loop", JUNE_20, colour="red")
    with pytest.raises(ValueError, match="kind"):
        make_task("teleport", JUNE_20)


def test_the_same_closed_loop_run_asked_for_by_several_sweeps_is_one_task():
    import dataclasses

    from plant_sim.loop.closed_loop import Scenario
    from plant_sim.reproduce import sweeps

    defaults = {f.name: f.default for f in dataclasses.fields(Scenario)}
    assert all(defaults[k] == v for k, v in sweeps.SCENARIO_DEFAULTS.items())
    base = {"p_min_kw": -100.0, "p_max_kw": 220.0, "seed": 0, "pv_minute_model": "wvm"}
    ref = sweeps.reference_task(JUNE_20, base)
    group = sweeps.grouping_tasks(JUNE_20, base, (1, 20))
    sw = sweeps.switching_tasks(JUNE_20, base, (0.0, 0.1))
    loss = sweeps.losses_tasks(JUNE_20, base, (70.0,))
    assert group[1] == group[3] == group[4] == ref == sw[0] == loss[0]
    assert sweeps.dr_task(JUNE_20, base, 0.7) == ref
    assert len({*group, *sw, *loss}) == 5  # 1 EWH group, 1 PV group, c_sw 0.1, no-DR, the reference
    assert group[0].params["n_ewh_groups"] == 1 and sw[1].params["c_sw_eur"] == 0.1


def test_code_version_is_stable_and_sensitive(tmp_path):
    (tmp_path / "plant_sim").mkdir()
    (tmp_path / "plant_sim" / "physics.py").write_text("X = 1\n")
    (tmp_path / "plant_sim" / "plots").mkdir()
    (tmp_path / "plant_sim" / "plots" / "feeder.py").write_text("Y = 1\n")
    v1 = code_version(tmp_path)
    assert v1 == code_version(tmp_path)
    (tmp_path / "plant_sim" / "plots" / "feeder.py").write_text("Y = 2\n")  # plotting does not decide numbers
    assert code_version(tmp_path) == v1
    (tmp_path / "plant_sim" / "reproduce").mkdir()
    (tmp_path / "plant_sim" / "reproduce" / "report.py").write_text("Z = 1\n")  # nor does the report
    assert code_version(tmp_path) == v1
    (tmp_path / "plant_sim" / "reproduce" / "runner.py").write_text("W = 1\n")  # the runner does
    v2 = code_version(tmp_path)
    assert v2 != v1
    (tmp_path / "plant_sim" / "physics.py").write_text("X = 2\n")
    assert code_version(tmp_path) not in (v1, v2)


def test_season_weeks_one_block_per_season():
    days = np.arange(np.datetime64("2015-01-01"), np.datetime64("2016-01-01")).astype("datetime64[m]")
    pv = np.zeros((365, 1440))
    pv[[40, 120, 200, 300], 720] = 1.0  # the sunniest day of each season
    blocks = season_weeks(days, pv.ravel(), 7)
    assert blocks == ((37, 7), (117, 7), (197, 7), (297, 7))


# -------------------------------------------------------------------------------------------- cache
def _fake(task):
    p = task.params
    return {"value": float(p["penetration"]) * 10 + float(p.get("c_sw_eur", 0.0))}


class CountingEngine(SerialEngine):
    def __init__(self):
        super().__init__()
        self.ran = []

    def map(self, fn, tasks, on_done=None):
        self.ran.extend(tasks)
        return super().map(fn, tasks, on_done)


def test_cache_repeated_run_executes_nothing_and_a_changed_task_reruns_alone(tmp_path):
    tasks = [make_task("loop", JUNE_20, mode="perfect", penetration=p) for p in (0.1, 0.2, 0.3)]
    eng = CountingEngine()
    first = CachedRunner(eng, ResultCache(tmp_path, "v1"), fn=_fake).run(tasks)
    assert len(eng.ran) == 3
    eng.ran.clear()
    runner = CachedRunner(eng, ResultCache(tmp_path, "v1"), fn=_fake)
    assert runner.run(tasks) == first and eng.ran == [] and runner.n_cached == 3
    changed = [tasks[0], make_task("loop", JUNE_20, mode="perfect", penetration=0.25), tasks[2]]
    out = runner.run(changed)
    assert eng.ran == [changed[1]] and out[1] == {"value": 2.5} and out[0] == first[0]
    eng.ran.clear()
    CachedRunner(eng, ResultCache(tmp_path, "v2"), fn=_fake).run(tasks)  # new code: everything reruns
    assert len(eng.ran) == 3


def test_cache_runs_duplicates_once_and_ignores_damaged_entries(tmp_path):
    t = make_task("loop", JUNE_20, mode="perfect", penetration=0.1)
    eng = CountingEngine()
    cache = ResultCache(tmp_path, "v1")
    assert CachedRunner(eng, cache, fn=_fake).run([t, t]) == [{"value": 1.0}] * 2
    assert len(eng.ran) == 1
    cache.path(t).write_text("{not json")
    assert cache.get(t) is None
    CachedRunner(eng, cache, fn=_fake).run([t])
    assert len(eng.ran) == 2 and cache.get(t) == {"value": 1.0}


# -------------------------------------------------------------------------------------------- queue
class OrderEngine(SerialEngine):
    """Records the order of submitted tasks; ``n_workers`` tasks may run at once (futures stay pending
    until :meth:`wait_first` finishes the oldest one), so priorities decide what starts next."""

    def __init__(self, n_workers):
        self.n_workers = n_workers
        self.started = []
        self._pending = []

    def submit(self, fn, task):
        from concurrent.futures import Future

        self.started.append(task)
        f = Future()
        self._pending.append((f, fn, task))
        return f

    def wait_first(self, futures):
        f, fn, task = self._pending.pop(0)
        f.set_result(fn(task))
        return [f]


def _pen(p, **kw):
    return make_task("loop", JUNE_20, mode="perfect", penetration=p, **kw)


def test_task_queue_runs_a_chain_ahead_of_the_sweeps_and_each_task_once(tmp_path):
    sweep = [_pen(0.1 * i) for i in range(1, 7)]
    eng = OrderEngine(n_workers=2)
    runner = CachedRunner(eng, ResultCache(tmp_path, "v1"), fn=_fake)
    queue = TaskQueue(runner)
    got = {}
    chain = [_pen(0.05, c_sw_eur=0.1), _pen(0.05, c_sw_eur=0.2), _pen(0.05, c_sw_eur=0.3)]

    def link(i):
        def done(out):
            got.setdefault("chain", []).append(out[0]["value"])
            if i + 1 < len(chain):
                queue.add([chain[i + 1]], 0, link(i + 1))

        return done

    queue.add([*sweep, sweep[0]], 2, lambda out: got.setdefault("sweeps", []).append(out))
    queue.add([chain[0]], 0, link(0))
    queue.add([sweep[1]], 1, lambda out: got.__setitem__("dup", out))  # queued: moves up, runs once
    queue.run()
    assert got["chain"] == [0.6, 0.7, 0.8]
    assert got["sweeps"] == [[_fake(t) for t in [*sweep, sweep[0]]]]  # once, in task order
    assert got["dup"] == [_fake(sweep[1])]
    assert len(eng.started) == len(set(eng.started)) == len(sweep) + len(chain)
    # the chain's first link starts at once; each next link starts as soon as a worker is free, before
    # the sweeps still waiting (one worker is always on a sweep, the other picks the chain up)
    starts = [eng.started.index(t) for t in chain]
    assert starts == [0, 2, 4]
    # the sweep point asked for again at priority 1 first, then the sweeps longest (highest penetration) first
    order = [t for t in eng.started if t in sweep]
    rest = sorted((t for t in sweep if t != sweep[1]), key=lambda t: -t.params["penetration"])
    assert order == [sweep[1], *rest]
    # a second queue on the same cache runs nothing
    eng2 = OrderEngine(n_workers=2)
    again = TaskQueue(CachedRunner(eng2, ResultCache(tmp_path, "v1"), fn=_fake))
    again.add(sweep, 2, lambda out: got.__setitem__("again", out))
    again.run()
    assert eng2.started == [] and got["again"] == got["sweeps"][0][:-1]


# ------------------------------------------------------------------------------------------- runner
def test_combine_summaries_sums_and_weights():
    a = {"days": 1, "switches_per_ewh_per_day": 4.0, "energy_shed_kwh": 1.0, "losses_kwh": 1.0}
    b = {"days": 3, "switches_per_ewh_per_day": 2.0, "energy_shed_kwh": 2.0, "losses_kwh": 3.0}
    for s, c in ((a, 100.0), (b, 300.0)):
        s.update(
            consumption_kwh=c,
            pv_fed_in_kwh=c / 2,
            max_voltage_rise_pu=0.01 * s["days"],
            min_voltage_pu=1.0 - 0.01 * s["days"],
            min_transformer_power_kw=-s["days"],
            max_transformer_power_kw=s["days"],
        )
    out = combine_summaries([a, b])
    assert out["days"] == 4 and out["energy_shed_kwh"] == 3.0
    assert out["switches_per_ewh_per_day"] == pytest.approx(2.5)
    assert out["losses_pct"] == pytest.approx(1.0) and out["penetration_fed_in_pct"] == pytest.approx(50.0)
    assert out["max_voltage_rise_pu"] == 0.03 and out["min_transformer_power_kw"] == -3


@pytest.mark.slow
def test_power_flow_only_load_correlation_equals_the_closed_loop():
    """The no-DR schedule does not depend on PV: one power flow per penetration gives the loop's count."""
    for pen in (0.5, 0.8):
        kw = {"mode": "no_dr", "penetration": pen, "p_min_kw": -155.0, "guard": False}
        fast = run_task(make_task("load_correlation", JUNE_20, **kw), direct_client)
        loop = run_task(make_task("loop", JUNE_20, **kw), direct_client)
        assert fast["violation_minutes"] == loop["violation_minutes"]
        assert fast["violation_node_minutes"] == loop["violation_node_minutes"]
        assert fast["max_voltage_rise_pu"] == pytest.approx(loop["max_voltage_rise_pu"], abs=1e-9)
        assert fast["switches_per_ewh_per_day"] == loop["switches_per_ewh_per_day"]
    assert fast["violation_minutes"] > 0  # 80 % violates on a June day


# ------------------------------------------------------------------------------------------- engines
@pytest.mark.slow
def test_local_cluster_with_two_workers_equals_serial():
    pytest.importorskip("distributed")
    from plant_sim.reproduce.engine import DaskEngine

    tasks = [
        make_task("loop", JUNE_20, mode="perfect", penetration=0.6, p_min_kw=-155.0),
        make_task("loop", JUNE_20, mode="perfect", penetration=0.6, p_min_kw=-155.0, c_sw_eur=0.1),
        make_task("load_correlation", JUNE_20, mode="no_dr", penetration=0.5, guard=False, p_min_kw=-155.0),
    ]
    serial = SerialEngine().map(_run, tasks)
    with DaskEngine(n_workers=2) as eng:
        assert eng.n_workers == 2
        seen = []
        dask = eng.map(_run, tasks, lambda t, r: seen.append(t))
        # the --dask-scheduler path: the same tasks sent to the running cluster by its address
        with DaskEngine(scheduler_address=eng.address) as remote:
            assert remote.n_workers == 2 and remote.cluster is None
            via_address = remote.map(_run, tasks[:1])
    assert sorted(map(repr, seen)) == sorted(map(repr, tasks))
    drop = {"wall_seconds", "solve_seconds", "http_seconds", "powerflow_seconds"}

    def same(a, b):
        return {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}

    assert all(same(s, d) for s, d in zip(serial, dask, strict=True))
    assert same(serial[0], via_address[0])


# --------------------------------------------------------------------------------------------- smoke
def _numbers(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _numbers(v)
    else:
        yield obj


GOLDEN_SMOKE = Path(__file__).resolve().parents[2] / "data" / "smoke_results.json"
GOLDEN_QUICK = Path(__file__).resolve().parents[2] / "data" / "quick_results.json"


def _assert_numeric_path() -> None:
    """The golden files' floating-point path is active (tests/conftest.py): numpy without its AVX-512 targets,
    OpenBLAS on its Haswell kernels. Without it the files' numbers need not hold on a CPU with AVX-512."""
    from plant_sim.reproduce.run import floating_point_path
    from tests.conftest import NUMERIC_PATH_ENV

    path = floating_point_path()
    wrong = {k: os.environ.get(k) for k, v in NUMERIC_PATH_ENV.items() if os.environ.get(k) != v}
    assert not wrong, f"numpy was imported before tests/conftest.py could set {sorted(wrong)}"
    assert not path["numpy_avx512"], "numpy's AVX-512 dispatch is on (NPY_DISABLE_CPU_FEATURES ignored)"


def test_the_run_records_its_floating_point_path():
    from plant_sim.reproduce.report import _floating_point_line
    from plant_sim.reproduce.run import floating_point_path
    from tests.conftest import NUMERIC_PATH_ENV

    path = floating_point_path()
    assert path == {
        "numpy_avx512": False,
        "npy_disable_cpu_features": NUMERIC_PATH_ENV["NPY_DISABLE_CPU_FEATURES"],
        "openblas_coretype": NUMERIC_PATH_ENV["OPENBLAS_CORETYPE"],
    }
    assert "AVX-512 loops off, OpenBLAS kernels Haswell" in _floating_point_line(path)[0]
    other = {"numpy_avx512": True, "npy_disable_cpu_features": None, "openblas_coretype": None}
    assert "AVX-512 loops on, OpenBLAS kernels chosen by the CPU" in _floating_point_line(other)[0]
    assert _floating_point_line(None) == []


def _golden(path: Path, results: dict) -> dict:
    """The committed results at ``path``; ``PVDR_UPDATE_GOLDEN=1`` writes ``results`` there instead."""
    _assert_numeric_path()
    if os.environ.get("PVDR_UPDATE_GOLDEN") == "1":
        kept = {k: v for k, v in results.items() if k != "run"}
        path.write_text(json.dumps(kept, indent=1, sort_keys=True) + "\n")
    return json.loads(path.read_text())


def _assert_same_numbers(got, want, path: str = "results") -> None:
    """``got`` equals ``want`` key by key (``run``, the timing and engine record, left out); floats to
    1e-9 relative (the last bits of a float may differ between CPUs' vector paths), the rest exactly."""
    if isinstance(want, dict):
        assert isinstance(got, dict), path
        keys = set(want) - {"run"}
        assert set(got) - {"run"} == keys, f"{path}: keys {sorted(set(got) ^ set(want) - {'run'})}"
        for k in sorted(keys):
            _assert_same_numbers(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), path
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _assert_same_numbers(g, w, f"{path}[{i}]")
    elif isinstance(want, float) and not isinstance(got, bool):
        assert isinstance(got, int | float), path
        assert math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-9), f"{path}: {got!r} != {want!r}"
    else:
        assert got == want, f"{path}: {got!r} != {want!r}"


def test_same_numbers_catches_a_moved_number():
    want = {"a": [1.0, {"b": 2}], "run": {"wall_seconds": 3.0}}
    _assert_same_numbers({"a": [1.0 + 1e-12, {"b": 2}], "run": {}}, want)
    bad_cases = (
        {"a": [1.001, {"b": 2}]},
        {"a": [1.0, {"b": 3}]},
        {"a": [1.0]},
        {"a": [1.0, {"b": 2}], "c": 1},
    )
    for bad in bad_cases:
        with pytest.raises(AssertionError):
            _assert_same_numbers(bad, want)


@pytest.mark.slow
def test_smoke_reproduction_writes_every_key_and_figure(tmp_path):
    from plant_sim.reproduce.run import reproduce_to

    paths = reproduce_to(tmp_path, "smoke", engine="serial", client_factory=direct_client)
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["variant"] == "smoke"
    keys = {"dachcz", "load_correlation", "dr", "dr_voltage_only", "dr_without_curtailment"}
    for group in ("hosting_capacity_pct", "kwp_per_household"):
        assert set(results[group]) == keys
        assert all(math.isfinite(v) for v in results[group].values())
    assert results["pv_minute_model"] == "wvm" and results["curtailment_limit_pct"] == 3.0
    assert math.isfinite(results["dr_shed_pct_at_hosting_capacity"])
    assert set(results["p_min_kw"]) == {"wvm", "point_sensor", "interpolated"}
    assert all(math.isfinite(p["p_min_kw"]) and p["derived"] for p in results["p_min_kw"].values())
    sens = results["sensitivity"]
    assert set(sens) == {"pv_minute_model", "flexible_energy_kwh_per_day"}
    assert set(sens["pv_minute_model"]) == {"wvm", "point_sensor", "interpolated"}
    assert set(sens["flexible_energy_kwh_per_day"]) == {"206", "360"}
    for entry in [*sens["pv_minute_model"].values(), *sens["flexible_energy_kwh_per_day"].values()]:
        assert set(entry["hosting_capacity_pct"]) == keys
        assert math.isfinite(entry["dr_shed_pct_at_hosting_capacity"])
    for name in ("load_correlation", "dr"):
        assert isinstance(results["hosting_search"][name]["non_monotone"], bool)
        assert results["hosting_search"][name]["runs"]
    for key in ("losses_pct_at_zero_pv", "min_loss_penetration_pct", "no_dr_switches_per_ewh_per_day"):
        assert math.isfinite(results[key]), key
    for key in ("mpc_vs_perfect", "day_ahead_vs_perfect"):
        assert math.isfinite(results[key]["total_cost_increase_pct"]), key
        shed = results[key]["energy_shed_increase_pct"]  # undefined when the perfect run sheds nothing
        at70 = results[key]["per_penetration"][0]
        assert math.isfinite(shed) if at70["perfect"]["mean"]["energy_shed_kwh"] > 1e-6 else shed is None
        assert len(results[key]["per_penetration"]) == 2
    for key in ("grouping", "switching_penalty", "losses"):
        rows = results[key]
        assert rows and all(isinstance(r, dict) for r in rows)
        for r in rows:
            assert all(v is None or isinstance(v, str | bool) or math.isfinite(v) for v in _numbers(r))
    assert results["settings"]["variant"]["name"] == "smoke"
    report = (tmp_path / "report.md").read_text()
    assert "smoke variant" in report
    embedded = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert sorted(embedded) == sorted(FIGURES)
    for name in FIGURES:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert paths["report"] == tmp_path / "report.md"

    # Every number equals the committed golden file (a refactoring must not move any).
    _assert_same_numbers(results, _golden(GOLDEN_SMOKE, results))

    # A second run takes everything from the cache.
    again = reproduce_to(tmp_path, "smoke", engine="serial", client_factory=direct_client)
    second = json.loads(again["results"].read_text())
    assert second["run"]["tasks_run"] == 0 and second["run"]["tasks_cached"] > 0
    assert second["hosting_capacity_pct"] == results["hosting_capacity_pct"]


@pytest.mark.slow
def test_quick_reproduction_equals_the_golden_file(tmp_path):
    """The quick variant, as ``pvdr reproduce --quick --workers 2`` runs it (fresh cache, two worker
    processes), gives every number of ``tests/data/quick_results.json``. Its solves end by their optimum or
    by the work limit, never by the wall clock, so this holds on any machine on the suite's floating-point
    path (tests/conftest.py) and under any load."""
    from plant_sim.reproduce.pipeline import MIP_MAX_NODES
    from plant_sim.reproduce.run import reproduce_to

    reproduce_to(tmp_path, "quick", engine="pool", workers=2, client_factory=direct_client)
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["run"]["tasks_cached"] == 0 and results["run"]["tasks_run"] > 100
    assert results["settings"]["solver_mip_max_nodes"] == MIP_MAX_NODES
    answers = results["controller_answers"]
    # no fallback: a fallback answer means a solve met the wall clock, which the work limit must prevent
    assert set(answers["by_source"]) <= {"optimal", "incumbent"} and answers["runs_with_fallback"] == 0
    _assert_same_numbers(results, _golden(GOLDEN_QUICK, results))


# ------------------------------------------------------------------------- pipeline (fabricated runs)
_MODEL_SHIFT = {"wvm": 0.0, "point_sensor": -0.06, "interpolated": 0.02}
_MODE_SHIFT = {"transformer": 0.0, "feeder_heads": 0.1, "voltage": 0.2}


def _fabricated_run(task):
    """Plausible results of every task kind, fast: DR fails on shed above 45 %, on voltage in a window."""
    p = task.params
    demand = float(p.get("ewh_demand_kwh_per_household_day", 1.03))
    shift = _MODEL_SHIFT[task.pv_minute_model] + 0.1 * (demand - 1.03)
    if task.kind == "backflow_limit":
        return {
            "p_min_kw": -150.0 - 100.0 * shift,
            "n_violating_minutes": 12,
            "penetrations_pct": [40.0, 70.0, 100.0],
            "quantile": float(p["p_min_quantile"]),
            "p_min_head_kw": [-90.0, -110.0],
        }
    shift += _MODE_SHIFT[p.get("controller_mode", "transformer")]
    pen = float(p["penetration"])
    minutes = max(0, round(1000 * (pen - 0.34 - shift)))
    if task.kind == "load_correlation":
        return {"violation_minutes": minutes, "max_voltage_rise_pu": 0.03 * pen / 0.34, "days": 2}
    mode = p["mode"]
    over = (0.5 + shift < pen < 0.55 + shift) or pen > 0.7 + shift  # non-monotone in voltage
    shed_pct = max(0.0, 20.0 * (pen - 0.3 - shift)) * (1.1 if mode != "perfect" else 1.0)
    pv = 1e4 * pen
    shed = shed_pct * pv / 100.0
    return {
        "violation_minutes": 7 if over else 0,
        "violation_node_minutes": 20 if over else 0,
        "max_voltage_rise_pu": 0.031 if over else 0.029,
        "pv_energy_kwh": pv,
        "energy_shed_kwh": shed,
        "energy_shed_planned_kwh": 0.7 * shed,
        "energy_shed_realtime_kwh": 0.3 * shed,
        "guard_heater_energy_kwh": 5.0 * pen,
        "guard_heater_minutes": int(60 * pen),
        "energy_shed_pct_of_available": shed_pct,
        "days_with_violations": [{"date": "2015-06-20", "minutes": 7}] if over else [],
        "top_shed_days": [{"date": "2015-06-21", "shed_kwh": shed, "guard_heater_kwh": 5.0 * pen}],
        "losses_pct": 1.0 + (pen - 0.25) ** 2,
        "losses_kwh": 10.0,
        "total_cost_eur": 100.0 + shed * 0.342 - 10 * pen + int(p.get("n_pv_groups", 20) < 20),
        "switches_per_ewh_per_day": 4.5 - float(p.get("c_sw_eur", 0.0)),
        "switches_commanded_per_ewh_per_day": 3.5 - float(p.get("c_sw_eur", 0.0)),
        "missed_control_hours": 0,
        "fallback_hours": 0,
        "decision_sources": {"optimal": 24},
        "days": 2,
    }


class _CountingSerial(SerialEngine):
    def __init__(self):
        super().__init__()
        self.seen = []

    def submit(self, fn, task):
        self.seen.append(task)
        return super().submit(fn, task)


def test_pipeline_on_fabricated_runs_gives_every_key_and_runs_each_task_once(tmp_path):
    from plant_sim.reproduce.pipeline import Settings, reproduce
    from plant_sim.reproduce.run import write_all

    eng = _CountingSerial()
    runner = CachedRunner(eng, ResultCache(tmp_path / "cache", "v1"), fn=_fabricated_run)
    r = reproduce("smoke", runner, Settings(curtailment_limit_pct=3.0))
    assert len(eng.seen) == len(set(eng.seen))  # identical tasks (DR scan on the losses grid) run once
    kinds = [t.kind for t in eng.seen]
    assert kinds.count("backflow_limit") == 4  # 3 PV models + 360 kWh/day
    keys = {"dachcz", "load_correlation", "dr", "dr_voltage_only", "dr_without_curtailment"}
    assert set(r["hosting_capacity_pct"]) == keys and set(r["kwp_per_household"]) == keys
    assert r["pv_minute_model"] == "wvm" and r["curtailment_limit_pct"] == 3.0
    assert set(r["p_min_kw"]) == {"wvm", "point_sensor", "interpolated"}
    assert r["p_min_kw"]["wvm"]["p_min_kw"] == -150.0 and r["p_min_kw"]["wvm"]["quantile"] == 0.0
    assert r["settings"]["p_min_kw"] == -150.0
    sens = r["sensitivity"]
    assert set(sens["pv_minute_model"]) == {"wvm", "point_sensor", "interpolated"}
    assert set(sens["flexible_energy_kwh_per_day"]) == {"206", "360"}
    flex = sens["flexible_energy_kwh_per_day"]
    assert flex["360"]["ewh_demand_kwh_per_household_day"] == pytest.approx(1.8)
    assert sens["flexible_energy_kwh_per_day"]["206"] is sens["pv_minute_model"]["wvm"]
    for e in [*sens["pv_minute_model"].values(), *sens["flexible_energy_kwh_per_day"].values()]:
        assert set(e["hosting_capacity_pct"]) == keys
        assert math.isfinite(e["dr_shed_pct_at_hosting_capacity"])
        assert isinstance(e["hosting_search"]["dr"]["non_monotone"], bool)
        assert isinstance(e["hosting_search"]["load_correlation"]["non_monotone"], bool)
    # a larger heater demand raises consumption: the same kWp is a lower penetration
    assert sens["flexible_energy_kwh_per_day"]["360"]["hosting_capacity_pct"]["dachcz"] < 28.57
    assert r["hosting_capacity_pct"]["dachcz"] == pytest.approx(28.57, abs=0.01)
    dr = r["hosting_search"]["dr"]
    assert dr["method"] == "scan_refine" and dr["runs"]
    assert all(set(row["passed"]) == set(keys) - {"dachcz", "load_correlation"} for row in dr["runs"])
    assert r["dr_shed_pct_at_hosting_capacity"] <= 3.0
    hc = r["hosting_capacity_pct"]
    assert hc["dr_without_curtailment"] <= hc["dr"] <= hc["dr_voltage_only"] + 1e-9
    for row in r["losses"] + r["grouping"] + r["switching_penalty"]:
        assert {"energy_shed_planned_kwh", "energy_shed_realtime_kwh", "guard_heater_energy_kwh"} <= set(row)
    # switches with the guard's switchings and the controller's commands alone, both reported
    for row in r["switching_penalty"]:
        c = row["c_sw_eur"]
        assert row["switches_per_ewh_per_day"] == pytest.approx(4.5 - c)
        assert row["switches_commanded_per_ewh_per_day"] == pytest.approx(3.5 - c)
    assert r["no_dr_switches_commanded_per_ewh_per_day"] == pytest.approx(3.5)
    assert r["settings"]["deadline_s"] == 300.0 and r["settings"]["solver_mip_max_nodes"] == 300
    # one entry per controller mode; the feeder-aware modes run DR only, with their own limits
    modes = r["controller_modes"]
    assert set(modes) == {"transformer", "feeder_heads", "voltage"}
    assert modes["transformer"]["hosting_capacity_pct"] == r["hosting_capacity_pct"]
    for m in ("feeder_heads", "voltage"):
        assert modes[m]["hosting_capacity_pct"]["load_correlation"] == hc["load_correlation"]
        assert modes[m]["hosting_capacity_pct"]["dr"] > hc["dr"]  # the fabricated modes shift DR up
    assert r["best_controller_mode"] == "voltage"
    lc_modes = {t.params.get("controller_mode") for t in eng.seen if t.kind == "load_correlation"}
    assert lc_modes == {None}
    heads = [t.params for t in eng.seen if t.params.get("controller_mode") == "feeder_heads"]
    assert heads and all(h["p_min_head_kw"] == (-90.0, -110.0) and h["p_min_kw"] == -220.0 for h in heads)
    for m, e in modes.items():
        assert e["at_70_pct"]["penetration_pct"] == pytest.approx(70.0)
        probe = e["hosting_capacity_pct"]["dr"] + 5.0
        assert e["probe_penetration_pct"] == pytest.approx(min(probe, 100.0)), m
        assert (
            e["minutes_over_limit_5_points_above_hosting_capacity"]
            == e["above_hosting_capacity"]["violation_minutes"]
        )
    # the smoke variant runs the grouping, switching and Table II studies in the best mode too
    b = r["best_controller_mode_studies"]
    assert b["status"] == "run" and b["controller_mode"] == "voltage"
    assert len(b["grouping"]) == len(r["grouping"]) and len(b["switching_penalty"]) == len(
        r["switching_penalty"]
    )
    grouped = [
        t for t in eng.seen if t.params.get("controller_mode") == "voltage" and "n_ewh_groups" in t.params
    ]
    # (20 groups, individual control, is the scenario default and shares the reference run)
    assert {t.params["n_ewh_groups"] for t in grouped} == set(r["settings"]["variant"]["n_groups"]) - {20}
    sw_voltage = {t.params.get("c_sw_eur") for t in eng.seen if t.params.get("controller_mode") == "voltage"}
    assert set(r["settings"]["variant"]["c_sw_eur"]) - {0.0} <= sw_voltage  # 0 is the default
    mpc_voltage = [
        t for t in eng.seen if t.params.get("controller_mode") == "voltage" and t.params["mode"] == "mpc"
    ]
    assert len(mpc_voltage) == len(r["settings"]["variant"]["forecast_seeds"])
    assert math.isfinite(b["mpc_vs_perfect"]["energy_shed_increase_pct"])
    # the report and the figures from these numbers
    paths = write_all(r, tmp_path / "out")
    report = paths["report"].read_text()
    for text in (
        "Grouping, switching penalty and Table II in the best mode (voltage) beside the paper's mode",
        "Table I under each PV minute model",
        "Table I per controller mode",
        "Best mode by DR hosting capacity: **voltage**",
        "360",
        "non-monotone",
        "guard on",
        "well above",
        "commanded alone",
        "work limit (300 branch-and-bound nodes per MIP run)",
        "the answer deadline (300 s) is a wall-clock backstop",
    ):
        assert text in report, text
    embedded = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert sorted(embedded) == sorted(FIGURES)
    saved = json.loads(paths["results"].read_text())
    assert saved["sensitivity"]["pv_minute_model"]["point_sensor"]["hosting_capacity_pct"].keys() == keys


def test_pipeline_with_a_given_p_min_and_no_sensitivity_runs_one_configuration_without_backflow_task():
    from plant_sim.reproduce.pipeline import Settings, reproduce

    eng = _CountingSerial()
    runner = CachedRunner(eng, None, fn=_fabricated_run)
    st = Settings(
        p_min_kw=-200.0, sensitivity=False, pv_minute_model="point_sensor", controller_modes=("transformer",)
    )
    r = reproduce("smoke", runner, st)
    assert all(t.kind != "backflow_limit" for t in eng.seen)
    assert {t.pv_minute_model for t in eng.seen} == {"point_sensor"}
    # every task that has a backflow limit has the given one; load correlation has none (no DR, no guard)
    assert {t.params["p_min_kw"] for t in eng.seen if t.kind != "load_correlation"} == {-200.0}
    assert all("p_min_kw" not in t.params for t in eng.seen if t.kind == "load_correlation")
    assert r["p_min_kw"] == {"point_sensor": {"p_min_kw": -200.0, "derived": False, "quantile": None}}
    assert list(r["sensitivity"]["pv_minute_model"]) == ["point_sensor"]
    assert list(r["controller_modes"]) == ["transformer"] and r["best_controller_mode"] == "transformer"
    assert r["best_controller_mode_studies"] == {"controller_mode": "transformer", "status": "paper_mode"}


def test_pipeline_with_a_given_p_min_still_derives_the_feeder_head_limits():
    from plant_sim.reproduce.pipeline import Settings, reproduce

    eng = _CountingSerial()
    runner = CachedRunner(eng, None, fn=_fabricated_run)
    st = Settings(p_min_kw=-200.0, sensitivity=False, controller_modes=("transformer", "feeder_heads"))
    r = reproduce("smoke", runner, st)
    assert [t.kind for t in eng.seen].count("backflow_limit") == 1
    paper = {
        t.params["p_min_kw"] for t in eng.seen if "controller_mode" not in t.params and "p_min_kw" in t.params
    }
    assert paper == {-200.0}
    heads = r["controller_modes"]["feeder_heads"]["p_min_kw"]["controller_mode_limits"]
    assert heads == {"p_min_kw": -220.0, "p_min_head_kw": (-90.0, -110.0)}


def test_best_mode_studies_can_be_switched_off(tmp_path):
    from plant_sim.reproduce.pipeline import Settings, reproduce

    eng = _CountingSerial()
    runner = CachedRunner(eng, ResultCache(tmp_path / "cache", "v1"), fn=_fabricated_run)
    st = Settings(sensitivity=False, controller_modes=("transformer", "voltage"), best_mode_studies=False)
    r = reproduce("smoke", runner, st)
    assert r["best_controller_mode"] == "voltage"
    assert r["best_controller_mode_studies"] == {"controller_mode": "voltage", "status": "not_run"}
    assert not [
        t for t in eng.seen if t.params.get("controller_mode") == "voltage" and t.params["mode"] == "mpc"
    ]
    assert r["settings"]["best_mode_studies"] is False


def test_settings_reject_an_unknown_controller_mode():
    from plant_sim.reproduce.pipeline import Settings

    with pytest.raises(ValueError, match="controller_modes"):
        Settings(controller_modes=("transformer", "voltages"))


def test_configurations_map_the_flexible_energy_to_the_heater_demand():
    from plant_sim.reproduce.pipeline import (
        Settings,
        configurations,
        demand_for_flexible_energy,
        flex_key,
    )
    from plant_sim.reproduce.scenarios import Variant

    v = Variant("x", ((0, 1),), ((0, 1),), ((0, 1),), ((0, 1),))
    cfgs = configurations(Settings(controller_modes=("transformer",)), v, 200)
    assert [c.name for c in cfgs] == ["wvm", "point_sensor", "interpolated", "wvm, 360 kWh/day"]
    assert cfgs[0].headline and not any(c.headline for c in cfgs[1:])
    modes = configurations(Settings(), v, 200)
    assert [(c.name, c.controller_mode) for c in modes[:3]] == [
        ("wvm", "transformer"),
        ("wvm, feeder_heads", "feeder_heads"),
        ("wvm, voltage", "voltage"),
    ]
    assert all(c.controller_mode == "transformer" for c in modes[3:])
    assert modes[1].scan_step == pytest.approx(v.sensitivity_scan_step_pct / 100)  # no mode step set
    coarse = Variant(
        "y",
        ((0, 1),),
        ((0, 1),),
        ((0, 1),),
        ((0, 1),),
        controller_modes=("transformer", "feeder_heads"),
        mode_scan_step_pct=10.0,
        mode_resolution_pct=2.5,
    )
    by_variant = configurations(Settings(sensitivity=False), coarse, 200)
    assert [c.controller_mode for c in by_variant] == ["transformer", "feeder_heads"]
    assert by_variant[1].scan_step == pytest.approx(0.10) and dict(by_variant[1].resolution)["dr"] == 0.025
    given = configurations(
        Settings(sensitivity=False, controller_modes=("transformer", "voltage")), coarse, 200
    )
    assert [c.controller_mode for c in given] == ["transformer", "voltage"]
    assert cfgs[0].ewh_demand_kwh_per_household_day is None  # the data's default, field not set
    assert cfgs[-1].ewh_demand_kwh_per_household_day == pytest.approx(1.8)
    assert cfgs[0].flexible_energy_kwh_per_day == pytest.approx(206.0) and flex_key(206.00000001) == "206"
    assert cfgs[0].scan_step == pytest.approx(v.scan_step_pct / 100)
    assert cfgs[1].scan_step == pytest.approx(v.sensitivity_scan_step_pct / 100)
    assert cfgs[0].scan_start(0.2857) == 0.2857  # the headline scans from the DACHCZ capacity
    assert cfgs[1].scan_start(0.2857) == pytest.approx(0.30)  # the sensitivities from their grid
    assert dict(cfgs[0].resolution)["dr"] == pytest.approx(v.resolution_pct / 100)
    assert dict(cfgs[0].resolution)["dr_voltage_only"] == pytest.approx(v.secondary_resolution_pct / 100)
    assert demand_for_flexible_energy(360.0, 200) == pytest.approx(1.8)
    head360 = configurations(
        Settings(flexible_energy_kwh_per_day=360.0, controller_modes=("transformer",)), v, 200
    )
    # with 360 kWh/day as the headline there is no separate 360 kWh/day sensitivity
    assert [c.name for c in head360] == ["wvm", "point_sensor", "interpolated"]
    with pytest.raises(ValueError, match="pv_minute_model"):
        Settings(pv_minute_model="fog")


@pytest.mark.parametrize("nodes", [0, -1, 2.5, True])
def test_a_bad_work_limit_of_the_reproduction_is_refused(nodes):
    from plant_sim.reproduce.pipeline import Settings

    with pytest.raises(ValueError, match="solver_mip_max_nodes"):
        Settings(solver_mip_max_nodes=nodes)


def test_a_tasks_work_limit_configures_its_controller_service():
    """``solver_mip_max_nodes`` of a task goes to the client factory as a service setting, not to the
    closed loop's scenario; a task without it opens the factory without arguments."""
    from contextlib import contextmanager

    from plant_sim.reproduce.runner import _open_controller, _scenario_kwargs

    opened = []

    @contextmanager
    def factory(**settings):
        opened.append(settings)
        yield None

    with_limit = make_task(
        "loop", JUNE_20, mode="perfect", penetration=0.6, deadline_s=300.0, solver_mip_max_nodes=300
    )
    with _open_controller(factory, with_limit.params):
        pass
    with _open_controller(factory, make_task("loop", JUNE_20, mode="perfect", deadline_s=10.0).params):
        pass
    service = {"solver_mip_max_nodes": 300, "deadline_default_s": 300.0, "deadline_max_s": 300.0}
    assert opened == [service, {}]
    assert "solver_mip_max_nodes" not in _scenario_kwargs(with_limit.params)


def test_every_engine_is_an_executor_with_the_same_answers():
    from plant_sim.reproduce.engine import InlineExecutor, PoolEngine

    tasks = [-3, 1, -2]
    seen = []
    with PoolEngine(2) as pool:
        assert pool.map(abs, tasks, lambda t, r: seen.append((t, r))) == [3, 1, 2]
        done = pool.wait_first([pool.submit(abs, -5)])
        assert [f.result() for f in done] == [5]
    assert sorted(seen) == [(-3, 3), (-2, 2), (1, 1)]
    assert SerialEngine().map(abs, tasks) == [3, 1, 2]
    failed = InlineExecutor().submit(int, "not a number")
    assert failed.done() and isinstance(failed.exception(), ValueError)


@pytest.mark.slow
def test_dask_engine_close_cancels_what_has_not_run():
    """A failed or interrupted run must not wait for the rest of the queue (one worker, four tasks)."""
    import time

    from plant_sim.reproduce.engine import DaskEngine

    eng = DaskEngine(n_workers=1)
    futures = [eng.submit(time.sleep, t) for t in (-1.0, 2.0, 2.0, 2.0)]  # sleep(-1) raises at once
    eng.wait_first(futures[:1])
    eng.close()
    completed = [f.done() and not f.cancelled() and f.exception() is None for f in futures[1:]]
    assert isinstance(futures[0].exception(), ValueError)
    assert not all(completed)


def test_a_task_with_feeder_head_limits_is_found_in_the_cache(tmp_path):
    task = make_task(
        "loop",
        ((0, 1),),
        mode="perfect",
        penetration=0.5,
        controller_mode="feeder_heads",
        p_min_head_kw=[-80, -99.5],
    )
    assert task.params["p_min_head_kw"] == (-80.0, -99.5)  # hashable, rounded
    cache = ResultCache(tmp_path, "v1")
    cache.put(task, {"x": 1.0})
    assert cache.get(task) == {"x": 1.0}  # the stored JSON lists compare equal to the task's tuples


def test_the_no_dr_schedule_of_a_task_runs_on_the_tasks_own_data():
    """The schedule a load-correlation or backflow-limit task derives keeps the task's feeder, user files and
    heater size: without them it would run on the embedded year and the reference heaters."""
    from plant_sim.reproduce.runner import _schedule_task
    from plant_sim.reproduce.scenarios import make_task

    task = make_task(
        "load_correlation", ((0, 2),), feeder='{"f":1}', data='{"load":"x"}', penetration=0.5,
        mode="no_dr", guard=False, ewh_p_rated_kw=3.0, ewh_storage_h=48.0,
    )  # fmt: skip
    sched = _schedule_task(task)
    assert sched.feeder == task.feeder and sched.data == task.data
    assert sched.params["ewh_p_rated_kw"] == 3.0 and sched.params["ewh_storage_h"] == 48.0
    assert "penetration" not in sched.params


def test_the_no_dr_schedule_is_the_same_on_every_pv_minute_model():
    """The schedule runs at zero PV, so the runner may run it on whichever year a task holds: two models'
    years give the same heater power bit for bit, and the memo returns it without running again."""
    from api.inprocess import direct_client
    from plant_sim.inputs.reference_data import load_reference_year
    from plant_sim.reproduce import runner
    from plant_sim.reproduce.scenarios import make_task

    task = runner._schedule_task(make_task("load_correlation", ((170, 1),), penetration=0.5))
    by_model = {}
    for model in ("wvm", "interpolated"):
        runner._SCHEDULES.clear()
        year = load_reference_year(pv_minute_model=model)
        by_model[model] = runner.no_dr_schedule(task, direct_client, year)
    np.testing.assert_array_equal(by_model["wvm"][1], by_model["interpolated"][1])
    assert by_model["wvm"][1].sum() > 0
    assert runner.no_dr_schedule(task, direct_client, None) is by_model["interpolated"]  # memoised
    runner._SCHEDULES.clear()


@pytest.mark.parametrize(("engine", "kept"), [("pool", True), ("serial", False)])
def test_a_run_keeps_its_year_folder_for_its_workers_only_while_it_runs(tmp_path, monkeypatch, engine, kept):
    """A pool or local Dask run names a year folder in its result cache for the workers and removes it (and
    the environment variable) afterwards, also when the study fails; a serial run has no workers to share
    with and names none."""
    import contextlib

    from plant_sim.inputs.feeder_year import YEAR_CACHE_ENV
    from plant_sim.reproduce import engine as engine_mod
    from plant_sim.reproduce import pipeline, run

    monkeypatch.delenv(YEAR_CACHE_ENV, raising=False)
    seen = []

    class _Engine(SerialEngine):
        pass

    @contextlib.contextmanager
    def fake_engine(name, n_workers=None, scheduler_address=None):
        yield _Engine()

    def fake_reproduce(variant, runner, settings, say):
        folder = os.environ.get(YEAR_CACHE_ENV)
        seen.append(folder)
        if folder is not None:
            assert Path(folder).is_dir() and Path(folder).parent == tmp_path / "cache"
        raise RuntimeError("study failed")

    monkeypatch.setattr(engine_mod, "make_engine", fake_engine)
    monkeypatch.setattr(pipeline, "reproduce", fake_reproduce)
    with pytest.raises(RuntimeError, match="study failed"):
        run.run_pipeline(tmp_path, "smoke", client_factory=direct_client, engine=engine)
    assert (seen[0] is not None) is kept
    assert YEAR_CACHE_ENV not in os.environ
    if kept:
        assert not Path(seen[0]).exists()


def test_a_voltage_mode_tasks_linear_check_is_the_same_whatever_its_records(monkeypatch):
    """The linear model's check of a voltage-mode block is taken once from the minutes over the limit of
    all its records: one-day records give the same numbers (p99 included) as one record of the block."""
    from api.inprocess import direct_client
    from plant_sim.loop import closed_loop
    from plant_sim.reproduce.runner import run_loop
    from plant_sim.reproduce.scenarios import make_task

    task = make_task(
        "loop", ((170, 2),), mode="perfect", guard=False, penetration=1.2, p_min_kw=-150.0,
        controller_mode="voltage",
    )  # fmt: skip
    whole = run_loop(task, direct_client)
    monkeypatch.setattr(closed_loop, "CHUNK_DAYS", 1)
    daily = run_loop(task, direct_client)
    check = whole["linear_rise_in_violations"]
    assert check["minutes"] > 10  # the guard is off: the plan alone leaves minutes over 3 %
    assert daily["linear_rise_in_violations"] == check
    assert daily["violation_minutes"] == whole["violation_minutes"] == check["minutes"]
    assert daily["blocks"] == whole["blocks"] == 1
