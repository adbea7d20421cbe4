"""The physical plant for a block of minutes: EWHs, PV curtailment, the real-time guard and the AC power flow.

EWHs follow the commanded on/off states and their own physical SoC (draws at minute resolution); PV follows
the commanded curtailment; the AC power flow gives every node's voltage and the feeder losses each minute.
A real-time guard (:mod:`plant_sim.loop.guard`) acts within the minute when what its limit
(``PlantConfig.guard_limit``) watches passes it: the transformer backflow past ``p_min_kw``, a feeder head
past its ``p_min_head_kw``, or a load bus's voltage rise past ``v_rise_limit_pu``. It first switches on
heaters that are off and not full, and sheds PV only for what they cannot absorb. Planned shed, guard
heater energy and guard shed are reported apart.

Curtailment commands are active-power limits per PV group [kW] (what an inverter accepts); a member's
limit is its share of the group limit by rated power. PV shed by the transformer guard is taken from every
PV unit in proportion to its current output (units that are off stay off) until the transformer power is
back at ``p_min_kw`` within ``GuardParams.tol_kw``; the row guards shed from the units most sensitive to
the worst violated row (:func:`plant_sim.loop.guard.shed_rows`).

How a block is computed: the heaters are first simulated under the commands and the power flow is
solved for every minute at once. From the first minute whose limit is passed, the guard runs
minute by minute (heater states and SoC depend on the previous minute), estimating the watched quantity
from the first solution and the change in heater power (the transformer:
:func:`plant_sim.loop.guard.load_sensitivity`; the rows: their sensitivities), until it holds no heater
any more; the commanded physics is then re-simulated from the actual SoC and the search goes on. Finally
every minute whose heater power changed is solved again, and PV is shed where the exact power flow still
passes the limit (the row guards: at most ``max_guard_iterations`` passes, then every unit affecting a
violated row is switched off).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from plant_sim.devices.ewh import ewh_step, heater_minute
from plant_sim.grid.powerflow import PowerFlowEngine
from plant_sim.loop.guard import (
    GUARD_LIMITS,
    GuardParams,
    GuardRows,
    absorbable_kw,
    head_rows,
    load_sensitivity,
    pick_order,
    release,
    release_rows,
    shed_rows,
    switch_on,
    switch_on_rows,
    voltage_rows,
)

#: The DACHCZ voltage-rise limit over the busbar [p.u.].
V_RISE_LIMIT_PU = 0.03


@dataclass(frozen=True, eq=False)
class PlantConfig:
    """Static description of the plant's controllable assets.

    Attributes
    ----------
    kwp_per_bus : installed PV per load bus, shape (n,) [kWp].
    ewh_capacity_kwh : storage capacity per bus heater, shape (n,) [kWh] (0 where a bus has none).
    ewh_p_rated_kw : rated power per bus heater, shape (n,) [kW].
    ewh_groups : member bus indices (0-based columns) of each EWH group.
    pv_groups : member bus indices of each PV group.
    p_min_kw : backflow limit at which the real-time guard acts [kW] (negative).
    guard : whether the real-time guard is active.
    guard_params : how the guard acts (heaters first, hysteresis, order, tolerance).
    bus_distance_km : cable distance of each load bus from the busbar, shape (n,) [km] (guard order ties).
    v_rise_limit_pu : voltage-rise limit for counting violations and for the voltage guard [p.u.]
        (DACHCZ: 0.03).
    guard_limit : what the guard keeps within its limit, one of :data:`~plant_sim.loop.guard.GUARD_LIMITS`:
        ``transformer`` (``p_transformer_kw >= p_min_kw``), ``feeder_heads`` (every outgoing feeder's head
        power >= its ``p_min_head_kw``) or ``voltage`` (every load bus's rise over the busbar
        <= ``v_rise_limit_pu - guard_params.v_tol_pu``).
    p_min_head_kw : backflow limit of each outgoing feeder head in feeder order [kW] (``feeder_heads``).
    bus_feeder : outgoing feeder (0, 1, ...) of each load bus, shape (n,) (``feeder_heads``;
        :func:`plant_sim.grid.network_model.bus_feeder`).
    v_sens_pu_per_kw : LinDistFlow rise at each load bus per kW injected at each load bus, shape (n, n)
        [p.u./kW] (``voltage``; :func:`plant_sim.grid.network_model.rise_sensitivity_pu_per_kw`).
    ewh_soc_min_kwh : the thermostat's comfort floor of each bus heater, shape (n,) [kWh]: below it the
        heater switches itself on whatever the command (``ewh_forced_on``); ``None``: 0 (only an empty
        tank does).
    """

    kwp_per_bus: np.ndarray
    ewh_capacity_kwh: np.ndarray
    ewh_p_rated_kw: np.ndarray
    ewh_groups: tuple[np.ndarray, ...]
    pv_groups: tuple[np.ndarray, ...]
    p_min_kw: float
    guard: bool = True
    guard_params: GuardParams = field(default_factory=GuardParams)
    bus_distance_km: np.ndarray | None = None
    v_rise_limit_pu: float = V_RISE_LIMIT_PU
    guard_limit: str = "transformer"
    p_min_head_kw: tuple[float, ...] = ()
    ewh_soc_min_kwh: np.ndarray | None = None
    bus_feeder: np.ndarray | None = None
    v_sens_pu_per_kw: np.ndarray | None = None

    def __post_init__(self) -> None:
        problems = []
        n = self.n_bus
        if self.guard_limit not in GUARD_LIMITS:
            problems.append(f"guard_limit must be one of {list(GUARD_LIMITS)}, got {self.guard_limit!r}")
        if self.guard_limit == "feeder_heads":
            problems += _head_problems(self.bus_feeder, self.p_min_head_kw, n)
        if self.guard_limit == "voltage":
            r = None if self.v_sens_pu_per_kw is None else np.asarray(self.v_sens_pu_per_kw, dtype=float)
            if r is None or r.shape != (n, n):
                got = None if r is None else r.shape
                problems.append(
                    f"v_sens_pu_per_kw must have shape ({n}, {n}) for guard_limit voltage, got {got}"
                )
            elif not (np.all(np.isfinite(r)) and np.all(r >= 0) and np.all(np.diag(r) > 0)):
                problems.append("v_sens_pu_per_kw must be finite, >= 0, with a positive diagonal")
            if not (np.isfinite(self.v_rise_limit_pu) and self.v_rise_limit_pu > self.guard_params.v_tol_pu):
                problems.append(
                    f"v_rise_limit_pu must be > guard_params.v_tol_pu ({self.guard_params.v_tol_pu}), "
                    f"got {self.v_rise_limit_pu!r}"
                )
        if problems:
            raise ValueError("; ".join(problems))

    def guard_rows(self) -> GuardRows | None:
        """The rows of a ``feeder_heads`` or ``voltage`` guard (``None`` for ``transformer``)."""
        if self.guard_limit == "feeder_heads":
            return head_rows(np.asarray(self.bus_feeder), self.guard_params.tol_kw)
        if self.guard_limit == "voltage":
            return voltage_rows(np.asarray(self.v_sens_pu_per_kw), self.guard_params.tol_kw)
        return None

    @property
    def n_bus(self) -> int:
        return int(np.asarray(self.kwp_per_bus).shape[0])

    @property
    def guard_tol_kw(self) -> float:
        """Tolerance of the guard [kW]."""
        return self.guard_params.tol_kw

    def ewh_group_matrix(self) -> np.ndarray:
        """(G, n) 0/1 membership of each bus heater in each EWH group."""
        m = np.zeros((len(self.ewh_groups), self.n_bus), dtype=bool)
        for g, members in enumerate(self.ewh_groups):
            m[g, np.asarray(members, dtype=int)] = True
        return m

    def pv_group_matrix(self) -> np.ndarray:
        """(S, n) 0/1 membership of each bus's PV in each PV group."""
        m = np.zeros((len(self.pv_groups), self.n_bus), dtype=bool)
        for s, members in enumerate(self.pv_groups):
            m[s, np.asarray(members, dtype=int)] = True
        return m


def _head_problems(bus_feeder: np.ndarray | None, p_min_head_kw: tuple[float, ...], n: int) -> list[str]:
    """What is wrong with a ``feeder_heads`` guard's ``bus_feeder`` (n,) and ``p_min_head_kw`` [kW]."""
    if bus_feeder is None or np.asarray(bus_feeder).shape != (n,):
        got = None if bus_feeder is None else np.asarray(bus_feeder).shape
        return [f"bus_feeder must have shape ({n},) for guard_limit feeder_heads, got {got}"]
    f = np.asarray(bus_feeder)
    if not np.issubdtype(f.dtype, np.integer) or f.min() < 0:
        return ["bus_feeder must hold feeder numbers 0, 1, ... (integers >= 0)"]
    n_feeder = int(f.max()) + 1
    if len(p_min_head_kw) != n_feeder:
        return [
            f"p_min_head_kw must have one limit per outgoing feeder ({n_feeder}) for guard_limit "
            f"feeder_heads, got {len(p_min_head_kw)}"
        ]
    if not all(np.isfinite(x) for x in p_min_head_kw):
        return [f"p_min_head_kw must be finite, got {p_min_head_kw!r}"]
    return []


@dataclass(frozen=True, eq=False)
class PlantMinutes:
    """What the physical plant did, minute by minute, over ``m`` minutes at ``n`` load buses.

    :func:`run_block` returns it for one block; :meth:`concatenate` joins the blocks of a closed-loop run.

    Attributes
    ----------
    soc_kwh : (m+1, n) heater SoC at the start of each minute and after the last [kWh].
    ewh_p_kw : (m, n) heater power [kW].
    ewh_on : (m, n) heater element actually on [bool].
    ewh_forced_on : (m, n) on by the safety thermostat against the command [bool].
    ewh_guard_on : (m, n) on by the real-time guard (not commanded) [bool].
    unmet_hot_water_kwh : (m, n) draw the tank could not deliver [kWh].
    pv_avail_kw : (m, n) available PV power [kW].
    pv_kw : (m, n) PV power fed in after all curtailment [kW].
    shed_planned_kw : (m, n) curtailed by the controller's commands [kW].
    shed_realtime_kw : (m, n) curtailed by the real-time guard [kW].
    p_transformer_kw : (m,) transformer (busbar) power, positive = import [kW].
    p_loss_kw : (m,) feeder line losses [kW].
    v_max_pu, v_min_pu : (m,) highest / lowest node voltage [p.u.].
    v_rise_max_pu : (m,) highest node voltage minus busbar voltage [p.u.].
    n_nodes_over_limit : (m,) load buses whose rise exceeds ``PlantConfig.v_rise_limit_pu`` [-].
    """

    soc_kwh: np.ndarray
    ewh_p_kw: np.ndarray
    ewh_on: np.ndarray
    ewh_forced_on: np.ndarray
    ewh_guard_on: np.ndarray
    unmet_hot_water_kwh: np.ndarray
    pv_avail_kw: np.ndarray
    pv_kw: np.ndarray
    shed_planned_kw: np.ndarray
    shed_realtime_kw: np.ndarray
    p_transformer_kw: np.ndarray
    p_loss_kw: np.ndarray
    v_max_pu: np.ndarray
    v_min_pu: np.ndarray
    v_rise_max_pu: np.ndarray
    n_nodes_over_limit: np.ndarray

    @classmethod
    def concatenate(cls, blocks: Sequence[PlantMinutes]) -> PlantMinutes:
        """Consecutive blocks as one record: every minute series joined in order; ``soc_kwh`` keeps the
        first block's start and the end of every minute (each block starts where the one before ended)."""
        if not blocks:
            raise ValueError("concatenate needs at least one block")
        joined = {
            f.name: np.concatenate([getattr(b, f.name) for b in blocks], axis=0)
            for f in fields(cls)
            if f.name != "soc_kwh"
        }
        soc = np.concatenate([blocks[0].soc_kwh[:1], *(b.soc_kwh[1:] for b in blocks)], axis=0)
        return cls(soc_kwh=soc, **joined)


@dataclass(frozen=True, eq=False)
class BlockResult:
    """Outcome of :func:`run_block`: the plant's minutes and the guard state the next block starts from.

    Attributes
    ----------
    plant : the block's minute record.
    guard_held_min : (n,) minutes each heater has been held on by the guard at the end of the block [-]
        (0: not held); pass it to the next block.
    """

    plant: PlantMinutes
    guard_held_min: np.ndarray


def soc_floor_kwh(config: PlantConfig) -> np.ndarray:
    """(n,) the heaters' comfort floor [kWh] (:attr:`PlantConfig.ewh_soc_min_kwh`, zeros by default)."""
    n = len(config.ewh_capacity_kwh)
    return np.zeros(n) if config.ewh_soc_min_kwh is None else np.asarray(config.ewh_soc_min_kwh, dtype=float)


def _member_limits(config: PlantConfig, limit_kw: np.ndarray, m: int) -> np.ndarray:
    """PV group limits [kW] (m, S) -> member limits (m, n) by rated-power share (``inf`` = no limit)."""
    kwp = np.asarray(config.kwp_per_bus, dtype=float)
    s_mat = config.pv_group_matrix()
    group_kwp = s_mat @ kwp
    share = np.where(s_mat, kwp[None, :] / np.where(group_kwp > 0, group_kwp, 1.0)[:, None], 0.0)
    limit = np.asarray(limit_kw, dtype=float).reshape(m, -1)
    member = np.full((m, config.n_bus), np.inf)
    for s in range(s_mat.shape[0]):
        cols = s_mat[s]
        lim = limit[:, [s]]
        # no limit (inf) stays no limit, also for members of zero rated power (inf * 0 would be nan)
        scaled = np.where(np.isinf(lim), np.inf, np.where(np.isinf(lim), 0.0, lim) * share[s, cols][None, :])
        member[:, cols] = np.minimum(member[:, cols], scaled)
    return member


@dataclass(eq=False)
class _Heaters:
    """A block's heater arrays, each (m, n) (``soc_kwh`` (m+1, n)), changed in place by the guard."""

    p_kw: np.ndarray
    soc_kwh: np.ndarray
    on: np.ndarray
    forced: np.ndarray
    unmet: np.ndarray
    guard_on: np.ndarray


def _resimulate(
    config: PlantConfig, heat: _Heaters, cmd: np.ndarray, draw: np.ndarray, t: int, cols: np.ndarray
):
    """The commanded physics of heaters ``cols`` from minute ``t`` on, from their SoC at ``t``."""
    if cols.size == 0:
        return
    cap = np.asarray(config.ewh_capacity_kwh, dtype=float)
    p_rated = np.asarray(config.ewh_p_rated_kw, dtype=float)
    sub = ewh_step(
        heat.soc_kwh[t, cols],
        cmd[t:, cols],
        draw[t:, cols],
        capacity_kwh=cap[cols],
        p_rated_kw=p_rated[cols],
        soc_min_kwh=soc_floor_kwh(config)[cols],
    )
    heat.p_kw[t:, cols] = sub.p_kw
    heat.soc_kwh[t:, cols] = sub.soc_kwh
    heat.on[t:, cols] = sub.on
    heat.forced[t:, cols] = sub.forced_on
    heat.unmet[t:, cols] = sub.unmet_kwh


def _row_guard(
    config: PlantConfig,
    rows: GuardRows,
    cmd: np.ndarray,
    draw: np.ndarray,
    heat: _Heaters,
    pv_kw: np.ndarray,
    margins: Callable[[np.ndarray], np.ndarray],
    resolve: Callable[[np.ndarray], None],
    held_min: np.ndarray,
    max_iterations: int,
) -> np.ndarray:
    """The ``feeder_heads`` / ``voltage`` guard on a block: heaters first, then PV, then the fallback.

    Parameters
    ----------
    config : the plant; rows : its guard rows (K of them).
    cmd : (m, n) commanded heater states [bool]; draw : (m, n) hot-water draw [kWh].
    heat : the heaters under the commands alone, changed in place.
    pv_kw : (m, n) PV fed in after the planned shed, changed in place by the guard's shed [kW].
    margins : ``margins(rows)`` -> (len(rows), K) row margins of the current solution of those minutes.
    resolve : solves the power flow of the given minutes again with the current heaters and PV.
    held_min : (n,) hold state at the start of the block [min].
    max_iterations : bound of the heater and the PV passes.

    Returns
    -------
    numpy.ndarray
        (n,) hold state at the end of the block [min].
    """
    m = cmd.shape[0]
    all_rows = np.arange(m)
    m_pf = margins(all_rows)  # (m, K) margins of the current power-flow solution
    held_end = np.asarray(held_min).copy()
    if config.guard_params.heaters_first and np.any(np.asarray(config.ewh_p_rated_kw) > 0):
        held_end = _row_heaters(
            config, rows, cmd, draw, heat, m_pf, margins, resolve, held_end, max_iterations
        )
    for _ in range(max_iterations):
        bad = np.flatnonzero((m_pf < rows.act_below).any(axis=1))
        if bad.size == 0:
            return held_end
        for t in bad:
            pv_kw[t] -= shed_rows(m_pf[t], rows, pv_kw[t])
        resolve(bad)
        m_pf[bad] = margins(bad)
    # fallback: every unit that affects a row still violated is switched off, then all PV of the minute
    bad = np.flatnonzero((m_pf < rows.act_below).any(axis=1))
    if bad.size:
        viol = (m_pf[bad] < rows.act_below).astype(float)
        pv_kw[bad] = np.where(viol @ (rows.sens > 0.0) > 0.0, 0.0, pv_kw[bad])
        resolve(bad)
        m_pf[bad] = margins(bad)
        bad = bad[(m_pf[bad] < rows.act_below).any(axis=1)]
        if bad.size:
            pv_kw[bad] = 0.0
            resolve(bad)
    return held_end


def _row_heaters(
    config: PlantConfig,
    rows: GuardRows,
    cmd: np.ndarray,
    draw: np.ndarray,
    heat: _Heaters,
    m_pf: np.ndarray,
    margins: Callable[[np.ndarray], np.ndarray],
    resolve: Callable[[np.ndarray], None],
    held_min: np.ndarray,
    max_iterations: int,
) -> np.ndarray:
    """The heater part of :func:`_row_guard` (``m_pf`` (m, K) is kept up to date in place); returns the
    hold state at the end of the block (n,) [min].

    From the first minute whose estimated margins pass a row's limit, the guard runs minute by minute
    (the estimate: the margins of the minute's power-flow solution plus ``sens`` times the change in
    heater power since), until it holds no heater; then the commanded physics is re-simulated from the
    actual SoC and the search goes on. Every minute whose heater power changed is solved again, and the
    guard goes again from the first minute still violated with a heater that could relieve it left off.
    """
    m, n = cmd.shape
    gp = config.guard_params
    cap = np.asarray(config.ewh_capacity_kwh, dtype=float)
    p_rated = np.asarray(config.ewh_p_rated_kw, dtype=float)
    distance = (
        np.zeros(n) if config.bus_distance_km is None else np.asarray(config.bus_distance_km, dtype=float)
    )
    present = p_rated > 0
    e_rated = p_rated / 60.0
    soc_min = soc_floor_kwh(config)
    sens_t = rows.sens.T
    p_heat_pf = heat.p_kw.copy()  # heater power of the minutes' current power-flow solution
    held_hist = np.zeros((m + 1, n), dtype=np.int64)  # hold state at the start of every minute
    held_hist[0] = held_min

    def minute(t: int, s: np.ndarray, held: np.ndarray, held_min: np.ndarray) -> np.ndarray:
        """Minute ``t`` with the guard acting; returns the heaters held on at its end."""
        on = cmd[t] | held
        d = draw[t]

        def physics(on: np.ndarray):
            return heater_minute(s, on, np.where(on, e_rated, 0.0), d, cap, e_rated, soc_min)

        e, s_new, f, u = physics(on)
        mg = m_pf[t] + rows.sens @ (e * 60.0 - p_heat_pf[t])
        if (mg < rows.act_below).any():
            absorb = absorbable_kw(s, d, cap, p_rated)
            candidate = present & ~on & (absorb > 1e-9)
            if candidate.any():
                share = np.divide(s, cap, out=np.ones_like(s), where=cap > 0)
                pick = switch_on_rows(mg, rows, candidate, absorb, share, distance)
                if pick.any():
                    held = held | pick
                    e, s_new, f, u = physics(on | pick)
        elif held.any():
            rel = release_rows(mg, rows, held, held_min, e * 60.0, s, cap, gp)
            if rel.any():
                held = held & ~rel
                e, s_new, f, u = physics(on & ~rel)
        held = held & (e > 0.0)  # a full tank's thermostat stops (and so releases) a guard heater
        heat.guard_on[t] = held
        heat.p_kw[t] = e * 60.0
        heat.on[t] = e > 0.0
        heat.forced[t] = f
        heat.unmet[t] = u
        heat.soc_kwh[t + 1] = s_new
        return held

    def sequential(t: int) -> None:
        """The guard minute by minute from ``t`` on (with the hold state ``held_hist[t]``)."""
        held_min = held_hist[t].copy()
        while t < m:
            if not held_min.any():
                est = m_pf[t:] + (heat.p_kw[t:] - p_heat_pf[t:]) @ sens_t
                late = np.flatnonzero((est < rows.act_below).any(axis=1))
                if late.size == 0:
                    held_hist[t + 1 :] = 0
                    return
                held_hist[t + 1 : t + int(late[0]) + 1] = 0
                t += int(late[0])
            touched = np.zeros(n, dtype=bool)  # heaters the guard held in this stretch
            while t < m:
                held_min[cmd[t]] = 0  # the plan takes over the heaters it commands on
                held = minute(t, heat.soc_kwh[t].copy(), held_min > 0, held_min)
                touched |= held
                held_min = np.where(held, held_min + 1, 0)
                held_hist[t + 1] = held_min
                t += 1
                if not held_min.any():
                    break
            if t < m:  # the commanded physics from the actual SoC on, for the heaters the guard moved
                _resimulate(config, heat, cmd, draw, t, np.flatnonzero(touched))
                # only those: a heater an earlier pass held on later in the block still heats there
                heat.guard_on[t:, touched] = False

    t_start = 0
    for _ in range(max_iterations):
        sequential(t_start)
        changed = np.flatnonzero(np.any(np.abs(heat.p_kw - p_heat_pf) > 1e-9, axis=1))
        if changed.size:
            resolve(changed)
            p_heat_pf[changed] = heat.p_kw[changed]
            m_pf[changed] = margins(changed)
        # a minute still violated with a heater that affects a violated row left off and not full
        viol = (m_pf < rows.act_below).astype(float)
        left_off = present[None, :] & ~cmd & ~heat.guard_on & (heat.soc_kwh[:-1] < cap[None, :] - 1e-6)
        useful = left_off & ((viol @ (rows.sens > 0.0)) > 0.0)
        again = np.flatnonzero(useful.any(axis=1))
        if again.size == 0:
            break
        t_start = int(again[0])
    return held_hist[m].copy()


def run_block(
    config: PlantConfig,
    engine: PowerFlowEngine,
    soc_kwh: np.ndarray,
    p_load_kw: np.ndarray,
    q_load_kvar: np.ndarray,
    pv_p_kw_per_kwp: np.ndarray,
    pv_q_kvar_per_kwp: np.ndarray,
    draw_kwh: np.ndarray,
    ewh_group_on: np.ndarray,
    pv_group_limit_kw: np.ndarray,
    guard_held_min: np.ndarray | None = None,
    max_guard_iterations: int = 8,
) -> BlockResult:
    """Simulate ``m`` minutes of the plant under the given commands.

    Parameters
    ----------
    config : the plant.
    engine : power flow of the plant's feeder (load-bus columns in the order of ``config``).
    soc_kwh : (n,) heater SoC at the start [kWh].
    p_load_kw, q_load_kvar : (m, n) passive load per bus [kW], [kvar].
    pv_p_kw_per_kwp, pv_q_kvar_per_kwp : PV output per kWp of each bus, shape (m, n), or (m,) for the same
        at every bus [kW/kWp], [kvar/kWp] (Q generated positive, i.e. it lowers the bus's reactive demand).
    draw_kwh : (m, n) hot-water draw per minute [kWh].
    ewh_group_on : (m, G) commanded state of each EWH group per minute [bool].
    pv_group_limit_kw : (m, S) commanded active-power limit of each PV group [kW] (``inf`` = no limit,
        0 = off).
    guard_held_min : (n,) the guard's hold state from the previous block (:attr:`BlockResult.guard_held_min`);
        default none held.
    max_guard_iterations : power-flow passes of the PV shedding (losses shift slightly as PV is reduced).

    Returns
    -------
    BlockResult
    """
    n = config.n_bus
    m = p_load_kw.shape[0]
    kwp = np.asarray(config.kwp_per_bus, dtype=float)
    cap = np.asarray(config.ewh_capacity_kwh, dtype=float)
    p_rated = np.asarray(config.ewh_p_rated_kw, dtype=float)
    g_mat = config.ewh_group_matrix()
    gp = config.guard_params
    cmd = (np.asarray(ewh_group_on, dtype=bool).reshape(m, -1).astype(np.int8) @ g_mat.astype(np.int8)) > 0
    draw = np.asarray(draw_kwh, dtype=float)
    heat = ewh_step(
        soc_kwh, cmd, draw, capacity_kwh=cap, p_rated_kw=p_rated, soc_min_kwh=soc_floor_kwh(config)
    )
    p_heat, soc = heat.p_kw, heat.soc_kwh
    ewh_on, forced, unmet = heat.on, heat.forced_on, heat.unmet_kwh
    guard_on = np.zeros((m, n), dtype=bool)

    pv_pu = np.asarray(pv_p_kw_per_kwp, dtype=float)
    pv_q_pu = np.asarray(pv_q_kvar_per_kwp, dtype=float)
    if pv_pu.ndim == 1:
        pv_pu, pv_q_pu = pv_pu[:, None], pv_q_pu[:, None]
    pv_avail = pv_pu * kwp[None, :]
    pv_out = np.minimum(pv_avail, _member_limits(config, pv_group_limit_kw, m))
    shed_planned = pv_avail - pv_out
    q_shape = np.broadcast_shapes(pv_pu.shape, pv_q_pu.shape)
    q_ratio = np.broadcast_to(np.divide(pv_q_pu, pv_pu, out=np.zeros(q_shape), where=pv_pu > 0), (m, n))
    pv_final = pv_out.copy()

    def solve(rows: np.ndarray | slice, pv: np.ndarray):
        return engine.run(
            p_load_kw[rows] + p_heat[rows] - pv,
            q_load_kvar[rows] - pv * q_ratio[rows],
            keep_v=True,
        )

    def over(v_pu: np.ndarray) -> np.ndarray:
        return (v_pu - engine.feeder.v_slack_pu > config.v_rise_limit_pu).sum(axis=1)

    res = solve(slice(None), pv_final)
    p_tr = res.p_slack_kw.copy()
    p_loss = res.p_loss_kw.copy()
    v_max = res.v_max_pu.copy()
    v_min = res.v_min_pu.copy()
    n_over = over(res.v_pu)
    v_bus = np.asarray(res.v_pu, dtype=float)  # (m, n) load-bus voltages of the current solution [p.u.]

    def resolve(rows: np.ndarray) -> None:
        """Solve the power flow of ``rows`` again with their current heater power and PV."""
        sub = solve(rows, pv_final[rows])
        p_tr[rows] = sub.p_slack_kw
        p_loss[rows] = sub.p_loss_kw
        v_max[rows] = sub.v_max_pu
        v_min[rows] = sub.v_min_pu
        n_over[rows] = over(sub.v_pu)
        v_bus[rows] = sub.v_pu

    held_min = np.zeros(n, dtype=np.int64) if guard_held_min is None else np.asarray(guard_held_min).copy()

    rows_model = config.guard_rows() if config.guard else None
    if rows_model is not None:
        if config.guard_limit == "voltage":
            r_self_pu_per_kw = np.diag(np.asarray(config.v_sens_pu_per_kw, dtype=float))
        heaters = _Heaters(p_heat.copy(), soc.copy(), ewh_on.copy(), forced.copy(), unmet.copy(), guard_on)
        p_heat, soc, ewh_on, forced, unmet = (
            heaters.p_kw,
            heaters.soc_kwh,
            heaters.on,
            heaters.forced,
            heaters.unmet,
        )

        def margins(rows: np.ndarray) -> np.ndarray:
            """(len(rows), K) margin of every guard row in the minutes ``rows`` from the current solution
            [kW] (:class:`~plant_sim.loop.guard.GuardRows`; the transformer's row last)."""
            if config.guard_limit == "voltage":
                rise = v_bus[rows] - engine.feeder.v_slack_pu
                own = ((config.v_rise_limit_pu - gp.v_tol_pu) - rise) / r_self_pu_per_kw[None, :]
            else:
                p_net = p_load_kw[rows] + p_heat[rows] - pv_final[rows]
                own = p_net @ rows_model.sens[:-1].T - np.asarray(config.p_min_head_kw, dtype=float)[None, :]
            return np.column_stack([own, p_tr[rows] - config.p_min_kw])

        held_min = _row_guard(
            config, rows_model, cmd, draw, heaters, pv_final, margins, resolve, held_min, max_guard_iterations
        )
    else:
        if config.guard and gp.heaters_first and np.any(p_rated > 0):
            p_heat, soc = p_heat.copy(), soc.copy()
            ewh_on, forced, unmet = ewh_on.copy(), forced.copy(), unmet.copy()
            p_heat_pf = p_heat.copy()  # heater power of the minutes' current power-flow solution
            kappa = load_sensitivity(p_tr, p_loss)
            distance = (
                np.zeros(n)
                if config.bus_distance_km is None
                else np.asarray(config.bus_distance_km, dtype=float)
            )
            present = p_rated > 0
            e_rated = p_rated / 60.0
            soc_min = soc_floor_kwh(config)
            held_hist = np.zeros((m + 1, n), dtype=np.int64)  # hold state at the start of every minute
            held_hist[0] = held_min

            def sequential(t: int) -> None:
                """The guard minute by minute from ``t`` on (with the hold state ``held_hist[t]``)."""
                held_min = held_hist[t].copy()
                while t < m:
                    if not held_min.any():
                        # transformer power estimated with the heater power of the current trajectory
                        p_tr_est = p_tr[t:] + kappa[t:] * (p_heat[t:].sum(axis=1) - p_heat_pf[t:].sum(axis=1))
                        late = np.flatnonzero(p_tr_est < config.p_min_kw - gp.tol_kw)
                        if late.size == 0:
                            held_hist[t + 1 :] = 0
                            return
                        held_hist[t + 1 : t + int(late[0]) + 1] = 0
                        t += int(late[0])
                    s = soc[t].copy()
                    touched = np.zeros(n, dtype=bool)  # heaters the guard held in this stretch
                    while t < m:
                        on_c = cmd[t]
                        held_min[on_c] = 0  # the plan takes over the heaters it commands on
                        held = held_min > 0
                        on = on_c | held
                        d = draw[t]
                        e, s_new, f, u = heater_minute(
                            s, on, np.where(on, e_rated, 0.0), d, cap, e_rated, soc_min
                        )
                        est = p_tr[t] + kappa[t] * (e.sum() * 60.0 - p_heat_pf[t].sum())
                        surplus = est - config.p_min_kw
                        if surplus < -gp.tol_kw:
                            absorb = absorbable_kw(s, d, cap, p_rated)
                            candidate = present & ~on & (absorb > 1e-9)
                            if candidate.any():
                                order = pick_order(s, cap, distance, gp.order)
                                pick = switch_on(-surplus, kappa[t], candidate, absorb, order)
                                if pick.any():
                                    held |= pick
                                    on = on | pick
                                    e, s_new, f, u = heater_minute(
                                        s, on, np.where(on, e_rated, 0.0), d, cap, e_rated, soc_min
                                    )
                        elif held.any():
                            rel = release(surplus, kappa[t], held, held_min, e * 60.0, s, cap, gp)
                            if rel.any():
                                held &= ~rel
                                on = on & ~rel
                                e, s_new, f, u = heater_minute(
                                    s, on, np.where(on, e_rated, 0.0), d, cap, e_rated, soc_min
                                )
                        held &= e > 0.0  # a full tank's thermostat stops (and so releases) a guard heater
                        touched |= held
                        guard_on[t] = held
                        held_min = np.where(held, held_min + 1, 0)
                        held_hist[t + 1] = held_min
                        p_heat[t] = e * 60.0
                        ewh_on[t] = e > 0.0
                        forced[t] = f
                        unmet[t] = u
                        soc[t + 1] = s_new
                        s = s_new
                        t += 1
                        if not held_min.any():
                            break
                    if t < m:  # the commanded physics from the actual SoC on, for the heaters the guard moved
                        cols = np.flatnonzero(touched)
                        if cols.size:
                            sub = ewh_step(
                                s[cols],
                                cmd[t:, cols],
                                draw[t:, cols],
                                capacity_kwh=cap[cols],
                                p_rated_kw=p_rated[cols],
                                soc_min_kwh=soc_min[cols],
                            )
                            p_heat[t:, cols] = sub.p_kw
                            soc[t:, cols] = sub.soc_kwh
                            ewh_on[t:, cols] = sub.on
                            forced[t:, cols] = sub.forced_on
                            unmet[t:, cols] = sub.unmet_kwh
                        guard_on[t:] = False

            t_start = 0
            for _ in range(max_guard_iterations):
                sequential(t_start)
                # minutes whose heater power moved (beyond rounding) since their power flow was solved
                rows = np.flatnonzero(np.any(np.abs(p_heat - p_heat_pf) > 1e-9, axis=1))
                if rows.size:
                    resolve(rows)
                    p_heat_pf[rows] = p_heat[rows]
                # a minute the estimate judged covered that still passes the limit, with a heater left off
                # and not full: the guard goes again from there (the power flow of that minute is now exact)
                left_off = present[None, :] & ~cmd & ~guard_on & (soc[:-1] < cap[None, :] - 1e-6)
                again = np.flatnonzero((p_tr < config.p_min_kw - gp.tol_kw) & left_off.any(axis=1))
                if again.size == 0:
                    break
                t_start = int(again[0])
            held_min = held_hist[m].copy()

        if config.guard:
            for _ in range(max_guard_iterations):
                rows = np.flatnonzero(p_tr < config.p_min_kw - gp.tol_kw)
                if rows.size == 0:
                    break
                deficit = config.p_min_kw - p_tr[rows]  # > 0 [kW]
                total = pv_final[rows].sum(axis=1)
                frac = np.clip(np.divide(deficit, total, out=np.ones_like(total), where=total > 0), 0.0, 1.0)
                pv_final[rows] *= (1.0 - frac)[:, None]
                resolve(rows)

    minutes = PlantMinutes(
        soc_kwh=soc,
        ewh_p_kw=p_heat,
        ewh_on=ewh_on,
        ewh_forced_on=forced,
        ewh_guard_on=guard_on,
        unmet_hot_water_kwh=unmet,
        pv_avail_kw=pv_avail,
        pv_kw=pv_final,
        shed_planned_kw=shed_planned,
        shed_realtime_kw=pv_out - pv_final,
        p_transformer_kw=p_tr,
        p_loss_kw=p_loss,
        v_max_pu=v_max,
        v_min_pu=v_min,
        v_rise_max_pu=v_max - engine.feeder.v_slack_pu,
        n_nodes_over_limit=n_over,
    )
    return BlockResult(plant=minutes, guard_held_min=held_min)
