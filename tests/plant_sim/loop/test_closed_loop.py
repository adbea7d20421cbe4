"""Closed-loop invariants on every operating mode (in-process controller, one summer day at 70 % PV).

The plant talks to the controller through :class:`api.client.ControllerClient` bound to the in-process app
(:func:`api.inprocess.in_process_client`), the same code path as over HTTP. Day 170 of the reference year
(2015-06-20) is a sunny day whose backflow passes ``p_min_kw`` without the guard, and it solves fast.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from api import errors
from api.client import ControllerClient
from api.inprocess import in_process_client
from plant_sim.grid.feeder_io import load_reference_feeder
from plant_sim.inputs.reference_data import load_reference_year
from plant_sim.loop.closed_loop import MODES, ClosedLoop, LoopResult, Scenario
from plant_sim.loop.invariants import invariants_report
from plant_sim.loop.summary import summarise

SUMMER_DAY = 170
P_MIN_KW = -140.0  # a limit the 70 % summer day passes without the guard
BALANCE_TOL_KW = 1e-5
TIMING_KEYS = ("solve_seconds", "http_seconds", "powerflow_seconds", "wall_seconds")


@pytest.fixture(scope="module")
def year():
    return load_reference_year(seed=0)


@pytest.fixture(scope="module")
def feeder():
    return load_reference_feeder()


def _scenario(mode: str, **kw: object) -> Scenario:
    base: dict[str, object] = {
        "mode": mode,
        "penetration": 0.7,
        "p_min_kw": P_MIN_KW,
        "start_day": SUMMER_DAY,
        "n_days": 1,
        "feeder_id": f"test-{mode.replace('_', '-')}",
    }
    base.update(kw)
    return Scenario(**base)  # type: ignore[arg-type]


def _run(year, feeder, scenario: Scenario, client: ControllerClient | None = None) -> LoopResult:
    if client is not None:
        return ClosedLoop(year, feeder, scenario, client).run()
    with in_process_client() as c:
        return ClosedLoop(year, feeder, scenario, c).run()


def _numbers(summary: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}


@pytest.fixture(scope="module")
def runs(year, feeder):
    """Each mode run twice on the same seed (guard on)."""
    return {mode: tuple(_run(year, feeder, _scenario(mode)) for _ in range(2)) for mode in MODES}


@pytest.mark.parametrize("mode", MODES)
def test_energy_balance_at_the_transformer(runs, mode):
    res = runs[mode][0]
    # PV fed in = available - planned shed - real-time shed, per bus and minute
    np.testing.assert_allclose(
        res.plant.pv_kw,
        res.plant.pv_avail_kw - res.plant.shed_planned_kw - res.plant.shed_realtime_kw,
        atol=1e-9,
    )
    assert np.all(res.plant.shed_planned_kw >= -1e-12) and np.all(res.plant.shed_realtime_kw >= -1e-12)
    assert np.all(res.plant.pv_kw >= -1e-12)
    # passive + EWH - PV fed in + losses = transformer power, every minute
    balance = (res.p_load_kw + res.plant.ewh_p_kw - res.plant.pv_kw).sum(axis=1) + res.plant.p_loss_kw
    np.testing.assert_allclose(balance, res.plant.p_transformer_kw, atol=BALANCE_TOL_KW)
    assert np.all(res.plant.p_loss_kw >= 0)


@pytest.mark.parametrize("mode", MODES)
def test_soc_within_bounds_and_hot_water_delivered(runs, feeder, mode):
    res = runs[mode][0]
    assert np.all(res.plant.soc_kwh >= -1e-12)
    assert np.all(res.plant.soc_kwh <= res.soc_max_kwh[None, :] + 1e-9)
    assert float(res.plant.unmet_hot_water_kwh.sum()) == 0.0
    assert summarise(res, feeder.has_ewh)["unmet_hot_water_kwh"] == 0.0


@pytest.mark.parametrize("mode", MODES)
def test_commanded_states_are_applied(runs, feeder, mode):
    res = runs[mode][0]
    has = feeder.has_ewh.astype(bool)
    guard = res.plant.ewh_guard_on[:, has]
    assert not np.any(guard & res.ewh_cmd[:, has])  # the guard switches on only what the plan left off
    # the applied state: the plan's command or the real-time guard
    cmd, p_kw, rated = res.ewh_cmd[:, has] | guard, res.plant.ewh_p_kw[:, has], res.ewh_p_rated_kw[has]
    forced, cap = res.plant.ewh_forced_on[:, has], res.soc_max_kwh[has]
    soc_after = res.plant.soc_kwh[1:, has]
    heating = p_kw > 0
    # off unless switched on, except the safety thermostat's forced-on minutes (which are switched off)
    assert not np.any(heating & ~cmd & ~forced)
    assert not np.any(forced & cmd)
    # commanded on: full rated power unless the thermostat stopped it at a full tank
    short = cmd & (p_kw < rated[None, :] - 1e-9)
    np.testing.assert_allclose(soc_after[short], np.broadcast_to(cap, soc_after.shape)[short], atol=1e-9)
    np.testing.assert_allclose(p_kw[cmd & ~short], np.broadcast_to(rated, p_kw.shape)[cmd & ~short])
    s = summarise(res, feeder.has_ewh)
    assert s["forced_on_minutes"] == int(res.plant.ewh_forced_on.sum())
    assert s["full_tank_stop_minutes"] == int(short.sum())
    # every heater of an EWH group gets the group's command
    for members in res.ewh_groups:
        assert np.all(res.ewh_cmd[:, members] == res.ewh_cmd[:, members[:1]])


@pytest.mark.parametrize("mode", MODES)
def test_deterministic_for_a_seed(runs, feeder, mode):
    a, b = runs[mode]
    assert _numbers(summarise(a, feeder.has_ewh)) == _numbers(summarise(b, feeder.has_ewh))
    np.testing.assert_array_equal(a.ewh_cmd, b.ewh_cmd)
    for name in ("ewh_p_kw", "pv_kw", "p_transformer_kw", "v_max_pu", "soc_kwh"):
        np.testing.assert_array_equal(getattr(a.plant, name), getattr(b.plant, name), err_msg=name)


def test_seeds_differ_in_mpc(runs, year, feeder):
    other = _run(year, feeder, _scenario("mpc", seed=1))
    a, b = summarise(runs["mpc"][0], feeder.has_ewh), summarise(other, feeder.has_ewh)
    assert not np.array_equal(
        runs["mpc"][0].plant.soc_kwh[0], other.plant.soc_kwh[0]
    )  # initial SoC is seeded
    assert a["total_cost_eur"] != b["total_cost_eur"]


@pytest.mark.parametrize("mode", MODES)
def test_guard_holds_p_min(runs, mode):
    res = runs[mode][0]
    assert np.all(res.plant.p_transformer_kw >= P_MIN_KW - 0.01 - 1e-6)
    assert res.control_hours == (24 if mode == "mpc" else 1)
    assert res.missed_hours == 0


def test_no_dr_ignores_pv(runs, year, feeder):
    """no_dr heats at the cheapest prices whatever the PV: its schedule is that of a feeder without PV."""
    no_pv = _run(year, feeder, _scenario("no_dr", penetration=0.0))
    np.testing.assert_array_equal(runs["no_dr"][0].ewh_cmd, no_pv.ewh_cmd)
    assert float(no_pv.plant.pv_avail_kw.sum()) == 0.0
    # heating happens in the cheapest hours: the energy-weighted price is at most the day's mean price
    res = runs["no_dr"][0]
    e_kw = res.plant.ewh_p_kw.sum(axis=1)
    assert (e_kw * res.price_eur_per_mwh).sum() / e_kw.sum() < res.price_eur_per_mwh.mean()


def test_no_guard_lets_the_backflow_pass_p_min(year, feeder):
    res = _run(year, feeder, _scenario("no_dr", guard=False))
    assert res.plant.p_transformer_kw.min() < P_MIN_KW - 1.0
    assert float(res.plant.shed_realtime_kw.sum()) == 0.0


class FlakyClient(ControllerClient):
    """A ControllerClient whose control requests fail (as transport errors) at the chosen hours.

    Records the plan of every answered hour so the test can check the plant kept the last one.
    """

    def __init__(self, inner: ControllerClient, fail_hours: set[int]) -> None:
        self.__dict__.update(inner.__dict__)
        self.fail_hours = fail_hours
        self.plans: dict[int, object] = {}

    def control(self, feeder_id, request, idempotency_key=None):  # type: ignore[no-untyped-def]
        hour = request.interval_start.hour
        if hour in self.fail_hours:
            raise errors.TransportError(f"POST control-requests: ConnectError: simulated outage at {hour}:00")
        answer = super().control(feeder_id, request, idempotency_key)
        self.plans[hour] = answer.plan
        return answer


def test_missed_hours_keep_the_last_plan(year, feeder):
    fail = {7, 12, 13}
    sc = _scenario("mpc", feeder_id="test-flaky")
    with in_process_client() as c:
        flaky = FlakyClient(c, fail)
        res = ClosedLoop(year, feeder, sc, flaky).run()
    assert res.missed_hours == len(fail)
    assert res.control_hours == 24
    assert sorted(flaky.plans) == sorted(set(range(24)) - fail)
    s = summarise(res, feeder.has_ewh)
    assert s["missed_control_hours"] == 3 and s["unmet_hot_water_kwh"] == 0.0
    # during every hour the plant applies the newest plan it has: the hour's own, else the last one
    for hour in range(24):
        source = max(h for h in flaky.plans if h <= hour)
        plan = flaky.plans[source]
        for g, members in enumerate(res.ewh_groups):
            on = next(p.on for p in plan.ewh if p.group_id == f"ewh-{g + 1}")  # type: ignore[attr-defined]
            k0 = hour * 6 - plan.start_step  # type: ignore[attr-defined]
            expected = np.repeat(np.asarray(on[k0 : k0 + 6], dtype=bool), 10)
            got = res.ewh_cmd[hour * 60 : hour * 60 + 60, members[0]]
            np.testing.assert_array_equal(got, expected, err_msg=f"hour {hour}, group {g + 1}")


def test_no_plan_for_the_day_leaves_heaters_to_their_thermostats(year, feeder):
    """day_ahead whose 00:00 request fails: no plan that day, heaters off unless forced or guarded."""
    with in_process_client() as c:
        flaky = FlakyClient(c, {0})
        res = ClosedLoop(year, feeder, _scenario("day_ahead", feeder_id="test-no-plan"), flaky).run()
    assert res.missed_hours == 1 and res.control_hours == 1
    assert not res.ewh_cmd.any()
    assert float(res.plant.shed_planned_kw.sum()) == 0.0
    assert np.all(res.plant.p_transformer_kw >= P_MIN_KW - 0.01 - 1e-6)
    assert np.array_equal(res.plant.ewh_p_kw > 0, res.plant.ewh_forced_on | res.plant.ewh_guard_on)
    assert res.plant.ewh_guard_on.any()  # the guard's heaters take the midday surplus first


@pytest.mark.parametrize("mode", MODES)
def test_invariants_module_holds_on_every_mode(runs, feeder, mode):
    report = invariants_report(runs[mode][0], feeder.has_ewh)
    assert report["all_hold"], report


def _with_plant(res: LoopResult, **changes) -> LoopResult:
    """``res`` with some of its plant minutes replaced."""
    return dataclasses.replace(res, plant=dataclasses.replace(res.plant, **changes))


def test_invariants_module_detects_broken_results(runs, feeder):
    res = runs["mpc"][0]
    broken = _with_plant(res, p_transformer_kw=res.plant.p_transformer_kw + 0.01)
    assert not invariants_report(broken, feeder.has_ewh)["energy_balance"]["ok"]
    cmd = res.ewh_cmd.copy()
    on_minutes = np.argwhere(res.plant.ewh_p_kw > 0)
    cmd[tuple(on_minutes[0])] = False  # heating although commanded off
    broken = dataclasses.replace(res, ewh_cmd=cmd)
    assert not invariants_report(broken, feeder.has_ewh)["commands_applied"]["ok"]
    soc = res.plant.soc_kwh.copy()
    soc[5, 0] = -0.1
    assert not invariants_report(_with_plant(res, soc_kwh=soc), feeder.has_ewh)["soc_bounds"]["ok"]
    # PV shed by the guard in a minute where a heater was left off with room: not heaters first
    off = ~(res.ewh_cmd | res.plant.ewh_guard_on) & (res.plant.soc_kwh[:-1] < res.soc_max_kwh[None, :] - 1e-6)
    t = int(np.flatnonzero(off.any(axis=1) & (res.plant.pv_kw.sum(axis=1) > 1.0))[0])
    shed = res.plant.shed_realtime_kw.copy()
    shed[t, 0] += 0.5
    pv = res.plant.pv_kw.copy()
    pv[t, 0] -= 0.5
    broken = _with_plant(res, shed_realtime_kw=shed, pv_kw=pv)
    assert not invariants_report(broken, feeder.has_ewh)["guard_heaters_first"]["ok"]
    # a minute whose backflow passes p_min_kw with the guard on
    p_tr = res.plant.p_transformer_kw.copy()
    p_tr[t] = P_MIN_KW - 1.0
    report = invariants_report(_with_plant(res, p_transformer_kw=p_tr), feeder.has_ewh)
    assert not report["guard_limit_held"]["ok"]
    assert report["guard_limit_held"]["max_violation"] == pytest.approx(1.0)


@pytest.mark.parametrize("chunk_days", [1, 2])
def test_a_run_in_chunks_is_the_whole_run(year, feeder, chunk_days):
    """Chunks carry SoC, guard hold, plan and measured power over: their minutes joined are the whole
    run's minutes, and their summaries combined are its summary, switchings across a boundary included."""
    from plant_sim.loop.plant import PlantMinutes
    from plant_sim.reproduce.runner import combine_summaries

    sc = _scenario("mpc", n_days=3, penetration=0.8)
    with in_process_client() as c:
        whole = ClosedLoop(year, feeder, sc, c).run()
    with in_process_client() as c:
        chunks = list(ClosedLoop(year, feeder, sc, c).run_chunks(chunk_days))
    assert [r.ewh_cmd.shape[0] for r in chunks] == [
        1440 * min(chunk_days, 3 - k) for k in range(0, 3, chunk_days)
    ]
    assert chunks[0].ewh_cmd_before is None and chunks[1].ewh_cmd_before is not None
    joined = PlantMinutes.concatenate([r.plant for r in chunks])
    for f in dataclasses.fields(PlantMinutes):
        np.testing.assert_array_equal(getattr(joined, f.name), getattr(whole.plant, f.name), err_msg=f.name)
    np.testing.assert_array_equal(np.concatenate([r.ewh_cmd for r in chunks]), whole.ewh_cmd)
    assert sum(r.control_hours for r in chunks) == whole.control_hours
    one = _numbers(summarise(whole, feeder.has_ewh))
    combined = _numbers(combine_summaries([summarise(r, feeder.has_ewh) for r in chunks]))
    assert one["switches_per_ewh_per_day"] > 0
    for key, value in one.items():
        if isinstance(value, float):
            assert combined[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
        else:
            assert combined[key] == value, key


def test_chunks_must_hold_a_day(year, feeder):
    with in_process_client() as c, pytest.raises(ValueError, match="chunk_days"):
        next(ClosedLoop(year, feeder, _scenario("perfect"), c).run_chunks(0))


def test_a_switching_into_a_continued_record_counts():
    from plant_sim.loop.summary import switches_per_ewh_per_day

    cmd = np.array([[True, False], [True, False]])
    has = np.array([True, True])
    assert switches_per_ewh_per_day(cmd, has, 1) == 0.0
    # heater 0 was off in the minute before (one switching on), heater 1 unchanged
    assert switches_per_ewh_per_day(cmd, has, 1, before=np.array([False, False])) == 0.5


def test_a_seasonal_hot_water_year_draws_each_days_share(year, feeder):
    """With the seasonal demand the plant's heaters deliver the day's factor times the mean demand (the
    energy balance of every tank: heating minus SoC gain), the controller is told the same draws, and no
    hot water goes unmet; the flat demand delivers the mean."""
    from plant_sim.devices.ewh import EwhParams
    from plant_sim.inputs.hot_water import seasonal_demand_factors

    winter_day = 40  # mid-February: the factor is near its top
    delivered = {}
    for season in ("flat", "seasonal"):
        sc = _scenario("perfect", start_day=winter_day, ewh=EwhParams(hot_water_season=season))
        with in_process_client() as c:
            loop = ClosedLoop(year, feeder, sc, c)
            res = loop.run()
            if season == "seasonal":
                told = loop._request(winter_day, 0, loop.soc0, 0.0).ewh_draw_forecasts
        heat_kwh = res.plant.ewh_p_kw.sum() / 60.0
        gain_kwh = (res.plant.soc_kwh[-1] - res.plant.soc_kwh[0]).sum()
        assert res.plant.unmet_hot_water_kwh.sum() == 0.0
        delivered[season] = heat_kwh - gain_kwh
    factor = float(seasonal_demand_factors(year.day_start)[winter_day])
    mean_kwh = float(loop.demand_kwh_day.sum())
    assert factor > 1.05
    assert delivered["flat"] == pytest.approx(mean_kwh, rel=1e-9)
    assert delivered["seasonal"] == pytest.approx(factor * mean_kwh, rel=1e-9)
    assert sum(sum(g.draw_kwh) for g in told) == pytest.approx(factor * mean_kwh, rel=1e-9)


def test_a_comfort_floor_overrides_the_plan_and_is_counted(year, feeder):
    """With a comfort floor at half the tank the heaters switch themselves on where the plan would let a
    tank fall below it: those minutes are counted, the tanks stay at the floor and no hot water goes
    unmet; without a floor the same run has fewer such minutes."""
    from plant_sim.devices.ewh import EwhParams

    runs = {}
    for frac in (0.0, 0.5):
        sc = _scenario("perfect", ewh=EwhParams(comfort_floor_frac=frac))
        res = _run(year, feeder, sc)
        runs[frac] = (res, summarise(res, feeder.has_ewh))
    res, summary = runs[0.5]
    has = res.soc_max_kwh > 0
    share = res.plant.soc_kwh[1:, has] / res.soc_max_kwh[has]
    share_free = runs[0.0][0].plant.soc_kwh[1:, has] / res.soc_max_kwh[has]
    assert share_free.min() < 0.4  # without a floor the plan takes tanks well below half
    assert summary["forced_on_minutes"] > runs[0.0][1]["forced_on_minutes"]
    # a tank that starts below the floor (the initial SoC is 20-80 %) is heated up to it within the first
    # hour; from then on it is held there, up to the draws of a few minutes above rated power
    assert share[180:].min() > 0.45
    assert summary["unmet_hot_water_kwh"] == 0.0


def test_a_comfort_floor_out_of_range_is_refused():
    from plant_sim.devices.ewh import EwhParams

    with pytest.raises(ValueError, match="comfort_floor_frac"):
        EwhParams(comfort_floor_frac=1.0)
