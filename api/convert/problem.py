"""A control request and its feeder's configuration as the controller's problem and solver options.

Every check of the request against the feeder is collected and raised once as
:class:`api.problems.InvalidInput` (JSON pointers into the request), so bad input never reaches the solver.
Pure functions: the caller reads the feeder, the day's prices and the last stored answer.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np

from api import schemas as s
from api.clock import STEP, local_standard
from api.convert.grid_rows import grid_rows
from api.decision import PreviousPlan
from api.problems import InvalidInput, pointer
from api.settings import SolverRoute
from controller.problem import ControlProblem, EwhGroup, PvControl, PvGroup, SolverOptions, validate_problem
from controller.quantile_plan import with_planning_curve
from controller.uncertainty import Uncertainty, UncertaintyMode

#: A stored answer (a :class:`api.schemas.ControlResponse` as parsed JSON).
StoredAnswer = dict[str, Any]

#: Tolerance of the SoC-above-capacity check [kWh].
_SOC_TOL_KWH = 1e-9
#: Tolerance of the PV peak's checks against the mean and the rating [kW].
_PEAK_TOL_KW = 1e-9


class _GroupEntry(Protocol):
    @property
    def group_id(self) -> str: ...


_Item = TypeVar("_Item", bound=_GroupEntry)


@dataclass(frozen=True)
class LastAnswer:
    """The feeder's last stored answer.

    Attributes
    ----------
    answer : the stored :class:`api.schemas.ControlResponse` as parsed JSON.
    config_version : version of the feeder configuration it was made with.
    """

    answer: StoredAnswer
    config_version: int


@dataclass(frozen=True)
class RequestSeries:
    """The request's values per group id, checked against the feeder.

    Attributes
    ----------
    soc_kwh : measured SoC per EWH group [kWh].
    pv_kw : PV forecast per PV group, (N,) [kW].
    draw_kwh : draw forecast per EWH group given in the request, (N,) [kWh] (others use the profile).
    pv_peak_kw : PV peak per step of the PV groups whose forecast gives one, (N,) [kW].
    pv_scenarios_kw, pv_upper_kw : PV scenarios (K lists of N) and upper bound (N,) of the PV groups
        whose forecast gives them [kW].
    """

    soc_kwh: dict[str, float]
    pv_kw: dict[str, list[float]]
    draw_kwh: dict[str, list[float]]
    pv_peak_kw: dict[str, list[float]] = field(default_factory=dict)
    pv_scenarios_kw: dict[str, list[list[float]]] = field(default_factory=dict)
    pv_upper_kw: dict[str, list[float]] = field(default_factory=dict)


@dataclass(frozen=True)
class BuiltProblem:
    """The problem to solve, how to solve it, the previous plan for the fallback and warnings.

    ``warnings`` not empty means the solver cannot run (no prices stored for the day).
    """

    problem: ControlProblem
    options: SolverOptions
    prev_plan: PreviousPlan | None
    warnings: tuple[str, ...]


def horizon(local: dt.datetime, timezone: str) -> tuple[int, int]:
    """``(start_step, n_steps)`` [-] of the horizon from ``local`` (feeder standard time) to midnight.

    Raises :class:`api.problems.InvalidInput` if ``local`` is not a full hour of ``timezone``'s standard time.
    """
    if local.minute or local.second:
        detail = f"must be a full hour of the feeder's standard time ({timezone}), got {local.isoformat()}"
        raise InvalidInput("interval_start is not a full hour", [(pointer(["interval_start"]), detail)])
    start_step = local.hour * s.STEPS_PER_HOUR
    return start_step, s.STEPS_PER_DAY - start_step


def _known_groups(
    items: Sequence[_Item],
    field: str,
    group_ids: list[str],
    kind: str,
    issues: list[tuple[str, str]],
    repeats: bool = False,
) -> Iterator[tuple[int, _Item]]:
    """``(index, item)`` of the entries of the request's list ``field`` that name a group of the feeder.

    Appends an issue to ``issues`` for each unknown group id and, unless ``repeats``, for each entry of
    a group already seen (only the first entry of a group is yielded then). Yields lazily, so the
    caller's own issues of an entry stay in the request's order.
    """
    seen: set[str] = set()
    for i, item in enumerate(items):
        if item.group_id not in group_ids:
            issues.append((pointer([field, i, "group_id"]), f"unknown {kind} group {item.group_id!r}"))
        elif item.group_id in seen and not repeats:
            issues.append((pointer([field, i, "group_id"]), f"{kind} group {item.group_id!r} repeated"))
        else:
            seen.add(item.group_id)
            yield i, item


def check_request(
    feeder_id: str, body: s.ControlRequestCreate, cfg: s.FeederConfig, local: dt.datetime, n_steps: int
) -> RequestSeries:
    """The request's values per group; raises :class:`api.problems.InvalidInput` with every misfit.

    Parameters
    ----------
    local : start of the horizon in the feeder's standard time.
    n_steps : steps from ``local`` to midnight [-]; every series must have exactly this many values.
    """
    issues: list[tuple[str, str]] = []
    midnight = (local.replace(hour=0) + dt.timedelta(days=1)).isoformat()

    def check_len(loc: list[str | int], values: list[float]) -> None:
        if len(values) > n_steps:
            issues.append(
                (
                    pointer(loc),
                    f"{len(values)} values from {local.isoformat()} run past midnight ({midnight}): "
                    f"expected {n_steps} 10-minute steps",
                )
            )
        elif len(values) < n_steps:
            issues.append(
                (
                    pointer(loc),
                    f"{len(values)} values do not reach midnight ({midnight}) from {local.isoformat()}: "
                    f"expected {n_steps} 10-minute steps",
                )
            )

    check_len(["p_load_forecast_kw"], body.p_load_forecast_kw)
    ewh_ids = [g.group_id for g in cfg.ewh_groups]
    pv_ids = [g.group_id for g in cfg.pv_groups]
    soc: dict[str, float] = {}
    for i, st in _known_groups(body.ewh_states, "ewh_states", ewh_ids, "EWH", issues):
        soc[st.group_id] = st.soc_kwh
        g = cfg.ewh_groups[ewh_ids.index(st.group_id)]
        if st.soc_kwh > g.soc_max_kwh + _SOC_TOL_KWH:
            issues.append(
                (
                    pointer(["ewh_states", i, "soc_kwh"]),
                    f"{st.soc_kwh:g} kWh exceeds the group's soc_max_kwh {g.soc_max_kwh:g}",
                )
            )
    missing = [gid for gid in ewh_ids if gid not in soc]
    if missing:
        issues.append((pointer(["ewh_states"]), f"missing SoC of EWH groups {missing}"))
    pv: dict[str, list[float]] = {}
    peaks: dict[str, list[float]] = {}
    for i, fc in _known_groups(body.pv_forecasts, "pv_forecasts", pv_ids, "PV", issues):
        pv[fc.group_id] = fc.p_kw
        check_len(["pv_forecasts", i, "p_kw"], fc.p_kw)
        if fc.p_peak_kw is not None:
            peaks[fc.group_id] = fc.p_peak_kw
            rated = cfg.pv_groups[pv_ids.index(fc.group_id)].p_rated_kw
            issues.extend(_peak_issues(["pv_forecasts", i, "p_peak_kw"], fc.p_kw, fc.p_peak_kw, rated))
    missing = [gid for gid in pv_ids if gid not in pv]
    if missing:
        issues.append((pointer(["pv_forecasts"]), f"missing PV forecasts of groups {missing}"))
    scenarios, upper = _uncertainty_series(body, pv_ids, check_len, issues)
    heads = {h.head_bus for h in cfg.feeder_heads}
    seen_heads: set[int] = set()
    for i, m in enumerate(body.p_feeder_heads_measured_kw or []):
        where = pointer(["p_feeder_heads_measured_kw", i, "head_bus"])
        if m.head_bus not in heads:
            issues.append((where, f"{m.head_bus} is not the head bus of one of the feeder's feeder_heads"))
        elif m.head_bus in seen_heads:
            issues.append((where, f"feeder head {m.head_bus} is measured twice"))
        seen_heads.add(m.head_bus)
    draws: dict[str, list[float]] = {}
    draw_forecasts = body.ewh_draw_forecasts or []
    for i, d in _known_groups(draw_forecasts, "ewh_draw_forecasts", ewh_ids, "EWH", issues, repeats=True):
        draws[d.group_id] = d.draw_kwh
        check_len(["ewh_draw_forecasts", i, "draw_kwh"], d.draw_kwh)
    if issues:
        raise InvalidInput(f"{len(issues)} field(s) do not fit feeder {feeder_id!r}", issues)
    return RequestSeries(
        soc_kwh=soc, pv_kw=pv, draw_kwh=draws, pv_peak_kw=peaks, pv_scenarios_kw=scenarios, pv_upper_kw=upper
    )


def _uncertainty_series(
    body: s.ControlRequestCreate,
    pv_ids: list[str],
    check_len: Callable[[list[str | int], list[float]], None],
    issues: list[tuple[str, str]],
) -> tuple[dict[str, list[list[float]]], dict[str, list[float]]]:
    """The PV scenarios and upper bounds of the request per PV group; issues for lengths, a differing
    number of scenarios, an upper bound below the forecast and a mode without the series it needs."""
    scenarios: dict[str, list[list[float]]] = {}
    upper: dict[str, list[float]] = {}
    counts: set[int] = set()
    for i, fc in enumerate(body.pv_forecasts):
        if fc.group_id not in pv_ids:
            continue
        if fc.p_scenarios_kw is not None:
            scenarios[fc.group_id] = fc.p_scenarios_kw
            counts.add(len(fc.p_scenarios_kw))
            for j, sc in enumerate(fc.p_scenarios_kw):
                check_len(["pv_forecasts", i, "p_scenarios_kw", j], sc)
        if fc.p_upper_kw is not None:
            upper[fc.group_id] = fc.p_upper_kw
            check_len(["pv_forecasts", i, "p_upper_kw"], fc.p_upper_kw)
            if len(fc.p_upper_kw) == len(fc.p_kw):
                below = np.flatnonzero(np.asarray(fc.p_upper_kw) < np.asarray(fc.p_kw) - _PEAK_TOL_KW)
                if below.size:
                    k = int(below[0])
                    issues.append(
                        (
                            pointer(["pv_forecasts", i, "p_upper_kw", k]),
                            f"{fc.p_upper_kw[k]:g} kW is below the forecast p_kw {fc.p_kw[k]:g} kW",
                        )
                    )
    if len(counts) > 1:
        issues.append(
            (
                pointer(["pv_forecasts"]),
                f"the PV forecasts give different numbers of scenarios {sorted(counts)}",
            )
        )
    mode = body.uncertainty.mode if body.uncertainty is not None else "deterministic"
    where = pointer(["uncertainty", "mode"])
    if mode in ("scenario", "chance") and sorted(scenarios) != sorted(pv_ids):
        lacking = [g for g in pv_ids if g not in scenarios]
        issues.append((where, f"mode {mode} needs p_scenarios_kw of every PV forecast, missing {lacking}"))
    if mode == "robust" and sorted(upper) != sorted(pv_ids):
        lacking = [g for g in pv_ids if g not in upper]
        issues.append((where, f"mode robust needs p_upper_kw of every PV forecast, missing {lacking}"))
    return scenarios, upper


def _peak_issues(
    loc: list[str | int], mean_kw: list[float], peak_kw: list[float], p_rated_kw: float
) -> list[tuple[str, str]]:
    """Issues of one forecast's ``p_peak_kw``: its length is p_kw's, each value within
    ``p_kw[k] .. max(p_rated_kw, p_kw[k])`` (the first misfit of each kind, at its index)."""
    if len(peak_kw) != len(mean_kw):
        return [(pointer(loc), f"{len(peak_kw)} values, p_kw has {len(mean_kw)}: one peak per step expected")]
    mean = np.asarray(mean_kw, dtype=float)
    peak = np.asarray(peak_kw, dtype=float)
    out = []
    below = np.flatnonzero(peak < mean - _PEAK_TOL_KW)
    if below.size:
        k = int(below[0])
        out.append(
            (
                pointer([*loc, k]),
                f"{peak[k]:g} kW is below the step's mean p_kw {mean[k]:g} kW ({below.size} step(s) below)",
            )
        )
    above = np.flatnonzero(peak > np.maximum(mean, p_rated_kw) + _PEAK_TOL_KW)
    if above.size:
        k = int(above[0])
        out.append(
            (
                pointer([*loc, k]),
                f"{peak[k]:g} kW exceeds the group's p_rated_kw {p_rated_kw:g} kW "
                f"({above.size} step(s) above)",
            )
        )
    return out


def margin_peak_kw(mean_kw: np.ndarray, p_rated_kw: float, margin_kw_per_kwp: float) -> np.ndarray | None:
    """The peak per step that a spike margin gives, (N,) [kW]; ``None`` at margin 0.

    ``min(p_rated_kw, mean + margin x p_rated_kw)`` at the steps with PV (mean > 0), the mean at the others
    and where the mean is already above the rating.

    Parameters
    ----------
    mean_kw : (N,) PV forecast, the step means [kW]. p_rated_kw : the group's rating [kWp].
    margin_kw_per_kwp : spike margin [kW/kWp], >= 0.
    """
    if margin_kw_per_kwp <= 0.0:
        return None
    mean = np.asarray(mean_kw, dtype=float)
    peak = np.minimum(mean + margin_kw_per_kwp * p_rated_kw, p_rated_kw)
    return np.where(mean > 0.0, np.maximum(peak, mean), mean)


def on_before(last: LastAnswer | None, interval_start_utc: dt.datetime, n_groups: int) -> list[bool]:
    """Heater states during the step before ``interval_start_utc``, (G,), from the last stored plan.

    All off when there is no stored plan, its group count differs, or it does not cover that step.
    """
    if last is None:
        return [False] * n_groups
    plan = last.answer["plan"]
    start = dt.datetime.fromisoformat(plan["interval_period"]["start"])
    j = round((interval_start_utc - start) / STEP) - 1
    ewh = plan["ewh"]
    if len(ewh) != n_groups:
        return [False] * n_groups
    if j == -1:
        return [bool(e["on_before"]) for e in ewh]
    if 0 <= j < plan["n_steps"]:
        return [bool(e["on"][j]) for e in ewh]
    return [False] * n_groups


def previous_plan(
    last: LastAnswer | None, config_version: int, timezone: str, local: dt.datetime
) -> PreviousPlan | None:
    """The last stored plan's heater states if it is of configuration ``config_version`` and of the
    standard-time day of ``local``."""
    if last is None or last.config_version != config_version:
        return None
    plan = last.answer["plan"]
    prev_start = dt.datetime.fromisoformat(plan["interval_period"]["start"])
    if local_standard(prev_start, timezone).date() != local.date():
        return None
    return np.asarray([e["on"] for e in plan["ewh"]], dtype=bool), plan["start_step"]


def mip_start(
    prev_plan: PreviousPlan | None, start_step: int, n_groups: int, n_steps: int
) -> np.ndarray | None:
    """The previous plan's heater states from ``start_step`` on, (G, N) 0/1 float; ``None`` unless they
    cover the horizon exactly."""
    if prev_plan is None:
        return None
    cand = prev_plan[0][:, start_step - prev_plan[1] :]
    return cand.astype(float) if cand.shape == (n_groups, n_steps) else None


def control_problem(
    body: s.ControlRequestCreate,
    cfg: s.FeederConfig,
    series: RequestSeries,
    start_step: int,
    price_eur_per_mwh: np.ndarray,
    ewh_on_before: list[bool],
) -> ControlProblem:
    """The controller problem of a checked request.

    Parameters
    ----------
    series : the request's values per group (:func:`check_request`).
    start_step : the horizon's first step of the day [-].
    price_eur_per_mwh : spot price per step of the horizon, (N,) [EUR/MWh].
    ewh_on_before : heater states during the step before the horizon, (G,).
    """
    groups = []
    for j, g in enumerate(cfg.ewh_groups):
        profile = np.asarray(g.draw_profile_kwh, dtype=float)
        draw = np.asarray(series.draw_kwh.get(g.group_id, profile[start_step:]), dtype=float)
        terminal = g.soc_terminal_min_kwh if g.soc_terminal_min_kwh is not None else float(profile[0])
        groups.append(
            EwhGroup(
                p_rated_kw=g.p_rated_kw,
                soc_kwh=series.soc_kwh[g.group_id],
                soc_max_kwh=g.soc_max_kwh,
                draw_kwh=draw,
                soc_terminal_min_kwh=min(terminal, g.soc_max_kwh),
                on_before=bool(ewh_on_before[j]),
                members=tuple(g.members),
            )
        )
    return ControlProblem(
        start_step=start_step,
        price_eur_per_mwh=price_eur_per_mwh,
        p_load_kw=np.asarray(body.p_load_forecast_kw, dtype=float),
        ewh_groups=tuple(groups),
        pv_groups=tuple(
            PvGroup(
                p_rated_kw=g.p_rated_kw,
                p_forecast_kw=np.asarray(series.pv_kw[g.group_id], dtype=float),
                control=PvControl(g.control),
                members=tuple(g.members),
                p_peak_kw=_group_peak(series, g, cfg.pv_spike_margin_kw_per_kwp),
            )
            for g in cfg.pv_groups
        ),
        p_min_kw=cfg.p_min_kw,
        p_max_kw=cfg.p_max_kw,
        c_shed_eur_per_kwh=cfg.c_shed_eur_per_kwh,
        c_sw_eur=cfg.c_sw_eur,
        ignore_grid=body.objective == "no_dr",
        grid_rows=grid_rows(cfg, np.asarray(body.p_load_forecast_kw, dtype=float)),
        uncertainty=_uncertainty(body, cfg, series),
    )


def _uncertainty(
    body: s.ControlRequestCreate, cfg: s.FeederConfig, series: RequestSeries
) -> Uncertainty | None:
    """The controller's :class:`~controller.uncertainty.Uncertainty` of a checked request (``None``:
    deterministic)."""
    u = body.uncertainty
    ids = [g.group_id for g in cfg.pv_groups]
    if u is None or u.mode == "deterministic" or not ids:
        return None
    scen = None
    if all(g in series.pv_scenarios_kw for g in ids):
        scen = np.asarray([series.pv_scenarios_kw[g] for g in ids], dtype=float).transpose(1, 0, 2)
    upper = None
    if all(g in series.pv_upper_kw for g in ids):
        upper = np.asarray([series.pv_upper_kw[g] for g in ids], dtype=float)
    return Uncertainty(
        mode=UncertaintyMode(u.mode),
        scenarios_kw=scen,
        upper_kw=upper,
        level=float(u.level),
        shared_steps=int(u.shared_steps),
        recourse=u.recourse,
    )


def _group_peak(series: RequestSeries, g: s.PvGroupConfig, margin_kw_per_kwp: float) -> np.ndarray | None:
    """The request's peak of PV group ``g``, else the feeder's margin's (:func:`margin_peak_kw`)."""
    given = series.pv_peak_kw.get(g.group_id)
    if given is not None:
        return np.asarray(given, dtype=float)
    return margin_peak_kw(np.asarray(series.pv_kw[g.group_id], dtype=float), g.p_rated_kw, margin_kw_per_kwp)


def build_problem(
    body: s.ControlRequestCreate,
    feeder: s.FeederPublic,
    price_day_eur_per_mwh: list[float] | None,
    last: LastAnswer | None,
    route: SolverRoute,
    deadline_s: float,
    series: RequestSeries | None = None,
) -> BuiltProblem:
    """Check ``body`` against ``feeder`` and convert it; raises :class:`api.problems.InvalidInput`.

    Parameters
    ----------
    price_day_eur_per_mwh : the day's 24 hourly spot prices [EUR/MWh]; ``None`` when none are stored
        (the problem gets zero prices and a warning that the solver was not run).
    last : the feeder's last stored answer (the heaters' state before the hour, the fallback plan).
    route : solver route; ``deadline_s`` becomes the solver's time limit [s].
    series : what :func:`check_request` gave for ``body`` and ``feeder``, when the caller has checked
        already; ``None``: checked here.
    """
    local = local_standard(body.interval_start, feeder.timezone)
    start_step, n = horizon(local, feeder.timezone)
    if series is None:
        series = check_request(feeder.feeder_id, body, feeder, local, n)
    ewh_on_before = on_before(last, body.interval_start.astimezone(dt.UTC), len(feeder.ewh_groups))
    warnings: list[str] = []
    if price_day_eur_per_mwh is None:
        warnings.append(f"no prices stored for {local.date().isoformat()}: the solver was not run")
        price = np.zeros(n)
    else:
        price = np.repeat(np.asarray(price_day_eur_per_mwh, dtype=float), s.STEPS_PER_HOUR)[start_step:]
    problem = control_problem(body, feeder, series, start_step, price, ewh_on_before)
    core_issues = validate_problem(problem)
    if core_issues:  # a safety net: the checks above should have caught everything
        raise InvalidInput(
            "the request does not make a valid control problem",
            [(pointer([]), str(i)) for i in core_issues],
        )
    # chance / robust: solve and answer the problem planned against the curve, so the PV setpoints are
    # the curve minus the shed planned against it (as for a request's own p_peak_kw)
    problem = with_planning_curve(problem)
    prev_plan = previous_plan(last, feeder.config_version, feeder.timezone, local)
    options = SolverOptions(
        route=route,
        time_limit_s=deadline_s,
        mip_start_ewh_on=mip_start(prev_plan, start_step, len(problem.ewh_groups), n),
    )
    return BuiltProblem(problem=problem, options=options, prev_plan=prev_plan, warnings=tuple(warnings))
