"""Physical invariants of a closed-loop run, checked minute by minute.

Used by the tests on short runs and by ``benchmarks/closed_loop.py`` on whole years, so a year run in any
mode says in its output whether every invariant held:

- ``energy_balance``: passive + EWH - PV fed in + line losses = transformer power, every minute [kW]
  (the losses are the slack power minus the injections of the power flow, so this checks that the
  recorded loads, heater powers and PV are the ones the power flow solved; the losses themselves are
  checked against pandapower's Newton-Raphson in ``tests/plant_sim/grid/test_powerflow.py``);
- ``pv_split``: PV fed in = available - planned shed - real-time shed, shed and feed-in >= 0 [kW];
- ``soc_bounds``: 0 <= SoC <= capacity for every heater and minute boundary [kWh];
- ``hot_water``: no unmet hot-water demand [kWh];
- ``commands_applied``: a heater heats only when commanded or switched on by the real-time guard (or
  forced on by its safety thermostat, which only happens while neither), at full rated power unless its
  tank is full; members of a group get the group's command;
- ``guard_heaters_first``: the guard switches on only heaters the plan left off, and sheds PV in a
  minute only when no heater was left off with room in its tank (heaters before PV); for the
  ``feeder_heads`` and ``voltage`` guards, per outgoing feeder: PV shed on a feeder only when no heater
  of that feeder was left off with room (the heaters of other feeders do not relieve its head or its
  buses' rise);
- ``guard_limit_held``: with the guard on, what it watches stays within its limits every minute: the
  transformer power >= ``p_min_kw - tol_kw`` (every guard limit), and every feeder head's power (sum
  of its buses' net load) >= its ``p_min_head_kw - tol_kw`` (``feeder_heads``) or no load bus over the
  rise limit (``voltage``) [kW, or minutes for ``voltage``].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant_sim.loop.closed_loop import LoopResult

#: Tolerance of the energy balance [kW] (the power flow solves to far tighter mismatches).
BALANCE_TOL_KW = 1e-5


@dataclass(frozen=True)
class Invariant:
    """One checked invariant: ``ok`` and the largest violation found (0 if none) in ``unit``."""

    name: str
    ok: bool
    max_violation: float
    unit: str

    def to_dict(self) -> dict[str, object]:
        return {"ok": self.ok, "max_violation": self.max_violation, "unit": self.unit}


def check_invariants(res: LoopResult, has_ewh: np.ndarray) -> list[Invariant]:
    """Every invariant of the module docstring on ``res``; ``has_ewh`` (n_bus,) marks buses with a heater."""
    plant = res.plant
    out: list[Invariant] = []
    balance = (res.p_load_kw + plant.ewh_p_kw - plant.pv_kw).sum(axis=1) + plant.p_loss_kw
    err = float(np.max(np.abs(balance - plant.p_transformer_kw), initial=0.0))
    neg_loss = float(max(-np.min(plant.p_loss_kw, initial=0.0), 0.0))
    out.append(
        Invariant("energy_balance", err <= BALANCE_TOL_KW and neg_loss == 0.0, max(err, neg_loss), "kW")
    )

    split = float(
        np.max(
            np.abs(plant.pv_kw - (plant.pv_avail_kw - plant.shed_planned_kw - plant.shed_realtime_kw)),
            initial=0.0,
        )
    )
    neg = float(
        max(
            -np.min(plant.shed_planned_kw, initial=0.0),
            -np.min(plant.shed_realtime_kw, initial=0.0),
            -np.min(plant.pv_kw, initial=0.0),
            0.0,
        )
    )
    out.append(Invariant("pv_split", split <= 1e-9 and neg <= 1e-12, max(split, neg), "kW"))

    below = float(max(-np.min(plant.soc_kwh, initial=0.0), 0.0))
    above = float(max(np.max(plant.soc_kwh - res.soc_max_kwh[None, :], initial=0.0), 0.0))
    out.append(Invariant("soc_bounds", below <= 1e-12 and above <= 1e-9, max(below, above), "kWh"))

    unmet = float(np.sum(plant.unmet_hot_water_kwh))
    out.append(Invariant("hot_water", unmet == 0.0, unmet, "kWh"))

    has = np.asarray(has_ewh, dtype=bool)
    guard = plant.ewh_guard_on[:, has]
    cmd = res.ewh_cmd[:, has] | guard
    p_kw, rated = plant.ewh_p_kw[:, has], res.ewh_p_rated_kw[has]
    forced, cap = plant.ewh_forced_on[:, has], res.soc_max_kwh[has]
    soc_after = plant.soc_kwh[1:, has]
    heating = p_kw > 0
    bad = int(np.sum(heating & ~cmd & ~forced)) + int(np.sum(forced & cmd))
    short = cmd & (p_kw < rated[None, :] - 1e-9)
    not_full = np.abs(soc_after - cap[None, :]) > 1e-9
    bad += int(np.sum(short & not_full))
    full_power = cmd & ~short
    bad += int(np.sum(np.abs(p_kw - rated[None, :])[full_power] > 1e-9))
    for members in res.ewh_groups:
        bad += int(np.sum(res.ewh_cmd[:, members] != res.ewh_cmd[:, members[:1]]))
    out.append(Invariant("commands_applied", bad == 0, float(bad), "heater-minutes"))

    out.append(_guard_limit_held(res))
    if not (res.scenario.guard and res.scenario.guard_params.heaters_first):
        out.append(Invariant("guard_heaters_first", True, 0.0, "minutes"))
        return out
    both = int(np.sum(guard & res.ewh_cmd[:, has]))
    room = plant.soc_kwh[:-1, has] < cap[None, :] - 1e-6
    left_off = room & ~cmd & (rated[None, :] > 0)
    if res.scenario.guard_limit == "transformer":
        shed_rt = plant.shed_realtime_kw.sum(axis=1) > 1e-9
        skipped = int(np.sum(shed_rt & left_off.any(axis=1)))
    else:
        feeders = _feeder_matrix(res)  # (F, n)
        shed_f = (plant.shed_realtime_kw @ feeders.T) > 1e-9  # (T, F)
        off_f = (left_off.astype(float) @ feeders[:, has].T) > 0  # (T, F)
        skipped = int(np.sum((shed_f & off_f).any(axis=1)))
    out.append(Invariant("guard_heaters_first", both + skipped == 0, float(both + skipped), "minutes"))
    return out


def _feeder_matrix(res: LoopResult) -> np.ndarray:
    """(F, n) 0/1 membership of each load bus in each outgoing feeder (``LoopResult.bus_feeder``)."""
    if res.bus_feeder is None:
        raise ValueError("the run records no bus_feeder: the feeder guards' invariants need it")
    f = np.asarray(res.bus_feeder, dtype=np.int64)
    return (np.arange(int(f.max()) + 1)[:, None] == f[None, :]).astype(float)


def _guard_limit_held(res: LoopResult) -> Invariant:
    """``guard_limit_held`` of the module docstring: the largest excess over the guard's limits [kW], or
    for the voltage guard the minutes over the rise limit or the transformer's."""
    sc, plant = res.scenario, res.plant
    if not sc.guard:
        return Invariant("guard_limit_held", True, 0.0, "kW")
    tol = sc.guard_params.tol_kw + 1e-6
    excess = (sc.p_min_kw - plant.p_transformer_kw)[:, None]  # (T, 1) [kW]
    if sc.guard_limit == "voltage":
        over = int(np.sum((plant.n_nodes_over_limit > 0) | (excess[:, 0] > tol)))
        return Invariant("guard_limit_held", over == 0, float(over), "minutes")
    if sc.guard_limit == "feeder_heads":
        p_net = res.p_load_kw + plant.ewh_p_kw - plant.pv_kw
        head_kw = p_net @ _feeder_matrix(res).T  # (T, F)
        excess = np.column_stack([np.asarray(sc.p_min_head_kw, dtype=float)[None, :] - head_kw, excess])
    worst = float(max(np.max(excess, initial=0.0), 0.0))
    return Invariant("guard_limit_held", worst <= tol, worst, "kW")


def invariants_report(res: LoopResult, has_ewh: np.ndarray) -> dict[str, object]:
    """``{"all_hold": bool, name: {...}}`` for JSON output."""
    checks = check_invariants(res, has_ewh)
    return {"all_hold": all(c.ok for c in checks), **{c.name: c.to_dict() for c in checks}}


__all__ = ["BALANCE_TOL_KW", "Invariant", "check_invariants", "invariants_report"]
