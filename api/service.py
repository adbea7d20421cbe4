"""The service layer: converts between the API schemas and the controller's dataclasses, stores state.

Raises :class:`api.problems.ServiceError` subclasses (rendered as problem+json by ``api.main``), never
``HTTPException``. Every check happens before anything is written or solved, so bad input neither reaches
the solver nor changes stored state.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import threading
import uuid
from dataclasses import dataclass, field
from typing import cast
from zoneinfo import ZoneInfo

import numpy as np
from sqlalchemy import Table, func, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import sessionmaker

from api import schemas as s
from api.db import CommandRow, ControlRequestRow, FeederRow, PriceRow
from api.problems import Conflict, InvalidInput, NotFound, pointer
from api.settings import SolverRoute
from api.solver_runner import RunOutcome
from controller.fallback import previous_plan_remainder, safe_rule, schedule_costs
from controller.problem import ControlProblem, EwhGroup, PvControl, PvGroup, SolverOptions, validate_problem
from controller.result import Schedule, SolveStatus

STEP = dt.timedelta(minutes=s.STEP_MIN)
_SHED_EPS_KW = 1e-6


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def local_standard(when: dt.datetime, timezone: str) -> dt.datetime:
    """``when`` as wall-clock time of ``timezone``'s standard time (no DST: every day has 144 steps)."""
    zone = ZoneInfo(timezone)
    local = when.astimezone(zone)
    std_offset = (local.utcoffset() or dt.timedelta()) - (local.dst() or dt.timedelta())
    return (when.astimezone(dt.UTC) + std_offset).replace(tzinfo=dt.timezone(std_offset))


def _feeder_public(row: FeederRow) -> s.FeederPublic:
    cfg = json.loads(row.config_json)
    return s.FeederPublic(
        feeder_id=row.feeder_id,
        config_version=row.config_version,
        created_at=row.created_at,
        updated_at=row.updated_at,
        **cfg,
    )


def _r(x: float) -> float:
    return round(float(x), 6)


def _rl(a: np.ndarray) -> list[float]:
    """``a`` rounded to 6 decimals as a list of floats (the API's resolution)."""
    return np.round(np.asarray(a, dtype=float), 6).tolist()


def _command_steps(commands: s.CommandSet) -> list[tuple[str, str, int, object, object, object]]:
    """``(kind, group_id, step, ewh_on, pv_setpoint_kw, pv_off)`` per group and step of ``commands``."""
    out: list[tuple[str, str, int, object, object, object]] = []
    for c in commands.ewh:
        out.extend(("ewh", c.group_id, k, v, None, None) for k, v in enumerate(c.on))
    for pc in commands.pv:
        for k, (sp, off) in enumerate(zip(pc.setpoint_kw, pc.off, strict=True)):
            out.append(("pv", pc.group_id, k, None, sp, off))
    return out


@dataclass
class PreparedControl:
    """A validated control request, ready to solve (or a stored answer to replay)."""

    feeder_id: str
    body: s.ControlRequestCreate
    config: s.FeederConfig
    config_version: int
    request_sha256: str
    idempotency_key: str | None
    interval_start_utc: dt.datetime
    local_start: dt.datetime
    deadline_s: float
    problem: ControlProblem | None = None
    options: SolverOptions | None = None
    prev_plan: tuple[np.ndarray, int] | None = None
    warnings: list[str] = field(default_factory=list)
    replay: s.ControlResponse | None = None


class Service:
    """Feeder configuration, prices, control requests, plans and the command audit log."""

    def __init__(
        self,
        factory: sessionmaker,
        deadline_default_s: float,
        deadline_max_s: float,
        route: SolverRoute,
        command_log: bool = True,
    ):
        self.factory = factory
        self.command_log = command_log
        self.deadline_default_s = deadline_default_s
        self.deadline_max_s = deadline_max_s
        self.route = route
        # SQLite allows one writer: serialising writes here avoids its busy-wait back-off under load.
        self._write_lock = threading.Lock()

    # ------------------------------------------------------------------------------------------ feeders
    def create_feeder(self, body: s.FeederCreate) -> s.FeederPublic:
        now = _now()
        cfg = body.model_dump(mode="json", exclude={"feeder_id"})
        with self.factory() as session:
            if session.get(FeederRow, body.feeder_id) is not None:
                raise Conflict(f"feeder {body.feeder_id!r} already exists; use PUT to update it")
            row = FeederRow(
                feeder_id=body.feeder_id,
                config_json=json.dumps(cfg),
                config_version=1,
                created_at=now,
                updated_at=now,
            )
            session.add(row)
            try:
                session.commit()
            except IntegrityError as exc:
                raise Conflict(f"feeder {body.feeder_id!r} already exists") from exc
            return _feeder_public(row)

    def update_feeder(self, feeder_id: str, body: s.FeederUpdate) -> s.FeederPublic:
        with self.factory() as session, session.begin():
            row = session.get(FeederRow, feeder_id)
            if row is None:
                raise NotFound(f"feeder {feeder_id!r} is not registered")
            row.config_json = json.dumps(body.model_dump(mode="json"))
            row.config_version += 1
            row.updated_at = _now()
            return _feeder_public(row)

    def get_feeder(self, feeder_id: str) -> s.FeederPublic:
        with self.factory() as session:
            row = session.get(FeederRow, feeder_id)
            if row is None:
                raise NotFound(f"feeder {feeder_id!r} is not registered")
            return _feeder_public(row)

    def list_feeders(self, allowed: frozenset[str] | None, limit: int, offset: int) -> s.FeederPage:
        with self.factory() as session:
            q = select(FeederRow)
            cq = select(func.count()).select_from(FeederRow)
            if allowed is not None:
                q = q.where(FeederRow.feeder_id.in_(allowed))
                cq = cq.where(FeederRow.feeder_id.in_(allowed))
            total = int(session.scalar(cq) or 0)
            rows = session.scalars(q.order_by(FeederRow.feeder_id).limit(limit).offset(offset)).all()
            items = [_feeder_public(r) for r in rows]
        nxt = offset + len(items) if offset + len(items) < total else None
        return s.FeederPage(items=items, total=total, limit=limit, offset=offset, next_offset=nxt)

    # ------------------------------------------------------------------------------------------ prices
    def put_prices(self, feeder_id: str, day: dt.date, body: s.PricesPut) -> s.PricesPublic:
        now = _now()
        with self.factory() as session, session.begin():
            if session.get(FeederRow, feeder_id) is None:
                raise NotFound(f"feeder {feeder_id!r} is not registered")
            row = session.get(PriceRow, (feeder_id, day.isoformat()))
            data = json.dumps(body.price_eur_per_mwh)
            if row is None:
                session.add(
                    PriceRow(feeder_id=feeder_id, day=day.isoformat(), price_json=data, updated_at=now)
                )
            else:
                row.price_json = data
                row.updated_at = now
        return s.PricesPublic(
            feeder_id=feeder_id, date=day, updated_at=now, price_eur_per_mwh=body.price_eur_per_mwh
        )

    def get_prices(self, feeder_id: str, day: dt.date) -> s.PricesPublic:
        with self.factory() as session:
            if session.get(FeederRow, feeder_id) is None:
                raise NotFound(f"feeder {feeder_id!r} is not registered")
            row = session.get(PriceRow, (feeder_id, day.isoformat()))
            if row is None:
                raise NotFound(f"no prices stored for feeder {feeder_id!r} on {day.isoformat()}")
            return s.PricesPublic(
                feeder_id=feeder_id,
                date=day,
                updated_at=row.updated_at,
                price_eur_per_mwh=json.loads(row.price_json),
            )

    # ------------------------------------------------------------------------------------------ control
    def prepare_control(
        self, feeder_id: str, body: s.ControlRequestCreate, idempotency_key: str | None
    ) -> PreparedControl:
        """Validate against the feeder, decide replay / conflict, and build the controller problem."""
        # canonical content: the body in field order (pydantic's serialiser) with the start in UTC
        canon = body.model_dump_json(exclude={"deadline_s", "interval_start"})
        start_iso = body.interval_start.astimezone(dt.UTC).isoformat()
        digest = hashlib.sha256(f"{start_iso}|{canon}".encode()).hexdigest()
        start_utc = body.interval_start.astimezone(dt.UTC)
        deadline_s = body.deadline_s if body.deadline_s is not None else self.deadline_default_s
        if deadline_s > self.deadline_max_s:
            raise InvalidInput(
                "deadline too long",
                [(pointer(["deadline_s"]), f"must be <= {self.deadline_max_s:g} s, got {deadline_s:g}")],
            )
        with self.factory() as session:
            frow = session.get(FeederRow, feeder_id)
            if frow is None:
                raise NotFound(f"feeder {feeder_id!r} is not registered")
            cfg = s.FeederConfig.model_validate_json(frow.config_json)
            if idempotency_key is not None:
                krow = session.scalar(
                    select(ControlRequestRow).where(
                        ControlRequestRow.feeder_id == feeder_id,
                        ControlRequestRow.idempotency_key == idempotency_key,
                    )
                )
                if krow is not None:
                    if krow.request_sha256 != digest:
                        raise Conflict(
                            f"Idempotency-Key {idempotency_key!r} was used for a different control request"
                        )
                    return self._replay(feeder_id, body, cfg, frow, digest, idempotency_key, krow, deadline_s)
            same = session.scalar(
                select(ControlRequestRow).where(
                    ControlRequestRow.feeder_id == feeder_id, ControlRequestRow.interval_start == start_utc
                )
            )
            if same is not None:
                if same.request_sha256 != digest:
                    raise Conflict(
                        f"a different control request for {start_utc.isoformat()} was already answered "
                        f"(control_request_id {same.control_request_id})"
                    )
                return self._replay(feeder_id, body, cfg, frow, digest, idempotency_key, same, deadline_s)
            last = session.scalar(
                select(ControlRequestRow)
                .where(ControlRequestRow.feeder_id == feeder_id)
                .order_by(ControlRequestRow.interval_start.desc())
                .limit(1)
            )
            local = local_standard(body.interval_start, cfg.timezone)
            prices = session.get(PriceRow, (feeder_id, local.date().isoformat()))
            price_day = json.loads(prices.price_json) if prices is not None else None
        if last is not None and last.interval_start > start_utc:
            raise Conflict(
                f"interval_start {start_utc.isoformat()} is older than the last answered hour "
                f"{last.interval_start.isoformat()}"
            )
        prep = PreparedControl(
            feeder_id=feeder_id,
            body=body,
            config=cfg,
            config_version=frow.config_version,
            request_sha256=digest,
            idempotency_key=idempotency_key,
            interval_start_utc=start_utc,
            local_start=local,
            deadline_s=deadline_s,
        )
        prev = json.loads(last.response_json) if last is not None else None
        prev_version = last.config_version if last is not None else None
        self._build_problem(prep, price_day, prev, prev_version)
        return prep

    def _replay(self, feeder_id, body, cfg, frow, digest, key, row, deadline_s) -> PreparedControl:  # type: ignore[no-untyped-def]
        prep = PreparedControl(
            feeder_id=feeder_id,
            body=body,
            config=cfg,
            config_version=frow.config_version,
            request_sha256=digest,
            idempotency_key=key,
            interval_start_utc=row.interval_start,
            local_start=local_standard(row.interval_start, cfg.timezone),
            deadline_s=deadline_s,
        )
        prep.replay = s.ControlResponse.model_validate_json(row.response_json)
        return prep

    def _build_problem(
        self,
        prep: PreparedControl,
        price_day: list[float] | None,
        prev: dict | None,
        prev_version: int | None,
    ) -> None:
        body, cfg, local = prep.body, prep.config, prep.local_start
        issues: list[tuple[str, str]] = []
        if local.minute or local.second:
            issues.append(
                (
                    pointer(["interval_start"]),
                    f"must be a full hour of the feeder's standard time ({cfg.timezone}), "
                    f"got {local.isoformat()}",
                )
            )
            raise InvalidInput("interval_start is not a full hour", issues)
        start_step = local.hour * s.STEPS_PER_HOUR
        n = s.STEPS_PER_DAY - start_step
        midnight = (local.replace(hour=0) + dt.timedelta(days=1)).isoformat()

        def check_len(loc: list[str | int], values: list[float]) -> None:
            if len(values) > n:
                issues.append(
                    (
                        pointer(loc),
                        f"{len(values)} values from {local.isoformat()} run past midnight ({midnight}): "
                        f"expected {n} 10-minute steps",
                    )
                )
            elif len(values) < n:
                issues.append(
                    (
                        pointer(loc),
                        f"{len(values)} values do not reach midnight ({midnight}) from {local.isoformat()}: "
                        f"expected {n} 10-minute steps",
                    )
                )

        check_len(["p_load_forecast_kw"], body.p_load_forecast_kw)
        ewh_ids = [g.group_id for g in cfg.ewh_groups]
        pv_ids = [g.group_id for g in cfg.pv_groups]
        soc: dict[str, float] = {}
        for i, st in enumerate(body.ewh_states):
            if st.group_id not in ewh_ids:
                issues.append((pointer(["ewh_states", i, "group_id"]), f"unknown EWH group {st.group_id!r}"))
            elif st.group_id in soc:
                issues.append((pointer(["ewh_states", i, "group_id"]), f"EWH group {st.group_id!r} repeated"))
            else:
                soc[st.group_id] = st.soc_kwh
                g = cfg.ewh_groups[ewh_ids.index(st.group_id)]
                if st.soc_kwh > g.soc_max_kwh + 1e-9:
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
        for i, fc in enumerate(body.pv_forecasts):
            if fc.group_id not in pv_ids:
                issues.append((pointer(["pv_forecasts", i, "group_id"]), f"unknown PV group {fc.group_id!r}"))
            elif fc.group_id in pv:
                issues.append(
                    (pointer(["pv_forecasts", i, "group_id"]), f"PV group {fc.group_id!r} repeated")
                )
            else:
                pv[fc.group_id] = fc.p_kw
                check_len(["pv_forecasts", i, "p_kw"], fc.p_kw)
        missing = [gid for gid in pv_ids if gid not in pv]
        if missing:
            issues.append((pointer(["pv_forecasts"]), f"missing PV forecasts of groups {missing}"))
        draws: dict[str, list[float]] = {}
        for i, d in enumerate(body.ewh_draw_forecasts or []):
            if d.group_id not in ewh_ids:
                issues.append(
                    (pointer(["ewh_draw_forecasts", i, "group_id"]), f"unknown EWH group {d.group_id!r}")
                )
            else:
                draws[d.group_id] = d.draw_kwh
                check_len(["ewh_draw_forecasts", i, "draw_kwh"], d.draw_kwh)
        if issues:
            raise InvalidInput(f"{len(issues)} field(s) do not fit feeder {prep.feeder_id!r}", issues)

        on_before = self._on_before(prep, prev, len(ewh_ids))
        if price_day is None:
            prep.warnings.append(f"no prices stored for {local.date().isoformat()}: the solver was not run")
            price = np.zeros(n)
        else:
            price = np.repeat(np.asarray(price_day, dtype=float), s.STEPS_PER_HOUR)[start_step:]
        groups = []
        for j, g in enumerate(cfg.ewh_groups):
            profile = np.asarray(g.draw_profile_kwh, dtype=float)
            draw = np.asarray(draws.get(g.group_id, profile[start_step:]), dtype=float)
            terminal = g.soc_terminal_min_kwh if g.soc_terminal_min_kwh is not None else float(profile[0])
            groups.append(
                EwhGroup(
                    p_rated_kw=g.p_rated_kw,
                    soc_kwh=soc[g.group_id],
                    soc_max_kwh=g.soc_max_kwh,
                    draw_kwh=draw,
                    soc_terminal_min_kwh=min(terminal, g.soc_max_kwh),
                    on_before=bool(on_before[j]),
                    members=tuple(g.members),
                )
            )
        problem = ControlProblem(
            start_step=start_step,
            price_eur_per_mwh=price,
            p_load_kw=np.asarray(body.p_load_forecast_kw, dtype=float),
            ewh_groups=tuple(groups),
            pv_groups=tuple(
                PvGroup(
                    p_rated_kw=g.p_rated_kw,
                    p_forecast_kw=np.asarray(pv[g.group_id], dtype=float),
                    control=PvControl(g.control),
                    members=tuple(g.members),
                )
                for g in cfg.pv_groups
            ),
            p_min_kw=cfg.p_min_kw,
            p_max_kw=cfg.p_max_kw,
            c_shed_eur_per_kwh=cfg.c_shed_eur_per_kwh,
            c_sw_eur=cfg.c_sw_eur,
            ignore_grid=body.objective == "no_dr",
        )
        core_issues = validate_problem(problem)
        if core_issues:  # a safety net: the checks above should have caught everything
            raise InvalidInput(
                "the request does not make a valid control problem",
                [(pointer([]), str(i)) for i in core_issues],
            )
        prep.problem = problem
        prep.prev_plan = None
        if prev is not None and prev_version == prep.config_version:
            plan = prev["plan"]
            prev_start = dt.datetime.fromisoformat(plan["interval_period"]["start"])
            if local_standard(prev_start, cfg.timezone).date() == local.date():
                prep.prev_plan = (np.asarray([e["on"] for e in plan["ewh"]], dtype=bool), plan["start_step"])
        mip_start = None
        if prep.prev_plan is not None:
            off = start_step - prep.prev_plan[1]
            cand = prep.prev_plan[0][:, off:]
            if cand.shape == (len(groups), n):
                mip_start = cand.astype(float)
        prep.options = SolverOptions(
            route=self.route, time_limit_s=prep.deadline_s, mip_start_ewh_on=mip_start
        )

    @staticmethod
    def _on_before(prep: PreparedControl, prev: dict | None, n_groups: int) -> list[bool]:
        """Heater states during the 10 minutes before the hour, from the last stored plan."""
        if prev is None:
            return [False] * n_groups
        plan = prev["plan"]
        start = dt.datetime.fromisoformat(plan["interval_period"]["start"])
        j = round((prep.interval_start_utc - start) / STEP) - 1
        ewh = plan["ewh"]
        if len(ewh) != n_groups:
            return [False] * n_groups
        if j == -1:
            return [bool(e["on_before"]) for e in ewh]
        if 0 <= j < plan["n_steps"]:
            return [bool(e["on"][j]) for e in ewh]
        return [False] * n_groups

    # ------------------------------------------------------------------------------------------ answers
    def decide(self, prep: PreparedControl, outcome: RunOutcome | None) -> s.ControlResponse:
        """Pick the schedule (optimum, incumbent, previous plan, safe rule) and build the answer."""
        problem = prep.problem
        assert problem is not None
        warnings = list(prep.warnings)
        result = outcome.result if outcome is not None else None
        schedule: Schedule | None = None
        source: str
        if result is not None and result.schedule is not None and self._usable(problem, result.schedule):
            schedule = result.schedule
            source = "optimal" if result.status == SolveStatus.OPTIMAL else "incumbent"
        else:
            if outcome is not None and outcome.status == "timeout":
                warnings.append(f"solver gave no answer within {outcome.time_limit_s:.3g} s")
            elif outcome is not None and outcome.status == "error":
                warnings.append("solver failed: " + (outcome.error or "unknown error"))
            elif outcome is not None and outcome.status == "skipped":
                warnings.append("no time left for the solver within the deadline")
            elif result is not None:
                warnings.append(f"solver returned {result.status.value} without a usable schedule")
            if prep.prev_plan is not None:
                schedule = previous_plan_remainder(problem, prep.prev_plan[0], prep.prev_plan[1])
            if schedule is not None:
                source = "previous_plan"
            else:
                schedule = safe_rule(problem)
                source = "safe_rule"
        if outcome is None:
            status = "not_run"
        elif outcome.status == "ok" and result is not None:
            status = result.status.value
        elif outcome.status == "skipped":
            status = "not_run"
        else:
            status = outcome.status
        ids = [g.group_id for g in prep.config.ewh_groups]
        diag = self._diagnostics(
            problem, schedule, source, status, result, outcome, prep.deadline_s, warnings, ids
        )
        return self._response(prep, schedule, diag)

    @staticmethod
    def _usable(problem: ControlProblem, sch: Schedule) -> bool:
        g, n, npv = len(problem.ewh_groups), problem.n_steps, len(problem.pv_groups)
        try:
            ok = (
                np.shape(sch.ewh_on) == (g, n)
                and np.shape(sch.pv_shed_kw) == (npv, n)
                and np.shape(sch.soc_kwh) == (g, n + 1)
                and np.shape(sch.p_transformer_kw) == (n,)
            )
            return bool(
                ok
                and np.all(np.isfinite(sch.pv_shed_kw))
                and np.all(np.isfinite(sch.soc_kwh))
                and np.all(np.isfinite(sch.p_transformer_kw))
            )
        except (TypeError, ValueError):
            return False

    @staticmethod
    def _diagnostics(problem, schedule, source, status, result, outcome, deadline_s, warnings, ids):  # type: ignore[no-untyped-def]
        def fin(x: float | None) -> float | None:
            return None if x is None or not np.isfinite(x) else _r(x)

        if source in ("optimal", "incumbent"):
            parts = {
                "objective_eur": fin(result.objective_eur),
                "spot_cost_eur": fin(result.spot_cost_eur),
                "shed_cost_eur": fin(result.shed_cost_eur),
                "switching_cost_eur": fin(result.switching_cost_eur),
                "slack_penalty_eur": fin(result.slack_penalty_eur),
            }
            gap = fin(result.mip_gap)
            violations = [
                s.Violation(
                    limit=v.limit,
                    group_id=ids[v.group] if v.group is not None and 0 <= v.group < len(ids) else None,
                    max_violation=_r(v.max_violation),
                    total=_r(v.total),
                    steps=[int(k) for k in v.steps],
                )
                for v in result.violations
                if np.isfinite(v.max_violation) and np.isfinite(v.total)
            ]
        else:
            parts = {k: _r(v) for k, v in schedule_costs(problem, schedule).items()}
            parts["slack_penalty_eur"] = None
            gap = None
            violations = []
        return s.Diagnostics(
            status=status,
            decision_source=source,
            fallback_used=source in ("previous_plan", "safe_rule"),
            termination=(result.termination if result is not None else status)[:200],
            route=(result.route if result is not None else source),
            mip_gap=gap,
            solve_time_s=_r(outcome.elapsed_s if outcome is not None else 0.0),
            solver_time_limit_s=_r(outcome.time_limit_s if outcome is not None else 0.0),
            deadline_s=deadline_s,
            violations=violations,
            warnings=warnings,
            **parts,
        )

    def _response(self, prep: PreparedControl, sch: Schedule, diag: s.Diagnostics) -> s.ControlResponse:
        problem = prep.problem
        assert problem is not None
        cfg = prep.config
        n = problem.n_steps
        h = min(s.STEPS_PER_HOUR, n)
        on = np.asarray(sch.ewh_on, dtype=bool)
        shed = np.asarray(sch.pv_shed_kw, dtype=float)
        ewh_plans, ewh_cmds, pv_plans, pv_cmds = [], [], [], []
        for j, g in enumerate(cfg.ewh_groups):
            ewh_plans.append(
                s.EwhPlan(
                    group_id=g.group_id,
                    on_before=problem.ewh_groups[j].on_before,
                    on=on[j].tolist(),
                    soc_kwh=_rl(sch.soc_kwh[j]),
                )
            )
            ewh_cmds.append(s.EwhCommand(group_id=g.group_id, on=on[j, :h].tolist()))
        for j, pg in enumerate(cfg.pv_groups):
            fc = np.asarray(problem.pv_groups[j].p_forecast_kw, dtype=float)
            sh = np.clip(shed[j], 0.0, fc)
            curtailed = sh > _SHED_EPS_KW
            if pg.control == "ramp":
                left = _rl(fc - sh)
                setpoint = [x if c else None for x, c in zip(left, curtailed.tolist(), strict=True)]
                off = [False] * n
            else:
                setpoint = [0.0 if c else None for c in curtailed.tolist()]
                off = curtailed.tolist()
            pv_plans.append(
                s.PvPlan(group_id=pg.group_id, control=pg.control, shed_kw=_rl(sh), setpoint_kw=setpoint)
            )
            pv_cmds.append(
                s.PvCommand(group_id=pg.group_id, control=pg.control, setpoint_kw=setpoint[:h], off=off[:h])
            )
        start = prep.body.interval_start
        rid = uuid.uuid4().hex
        plan = s.PlanPublic(
            feeder_id=prep.feeder_id,
            control_request_id=rid,
            interval_period=s.IntervalPeriod(start=start, duration=s.iso_duration(n * s.STEP_MIN)),
            start_step=problem.start_step,
            n_steps=n,
            ewh=ewh_plans,
            pv=pv_plans,
            p_transformer_kw=_rl(sch.p_transformer_kw),
        )
        commands = s.CommandSet(
            interval_period=s.IntervalPeriod(start=start, duration=s.iso_duration(h * s.STEP_MIN)),
            ewh=ewh_cmds,
            pv=pv_cmds,
        )
        return s.ControlResponse(
            control_request_id=rid,
            feeder_id=prep.feeder_id,
            interval_start=start,
            created_at=_now(),
            commands=commands,
            plan=plan,
            diagnostics=diag,
        )

    def store_control(
        self, prep: PreparedControl, answer: s.ControlResponse
    ) -> tuple[s.ControlResponse, bool]:
        """Store the answer and its commands; ``(answer, replayed)``: a concurrent twin may have won."""
        row = ControlRequestRow(
            control_request_id=answer.control_request_id,
            feeder_id=prep.feeder_id,
            interval_start=prep.interval_start_utc,
            idempotency_key=prep.idempotency_key,
            request_sha256=prep.request_sha256,
            config_version=prep.config_version,
            decision_source=answer.diagnostics.decision_source,
            response_json=answer.model_dump_json(),
            created_at=answer.created_at,
        )
        cmds = _command_steps(answer.commands) if self.command_log else []
        start = prep.interval_start_utc
        with self._write_lock, self.factory() as session:
            session.add(row)
            try:
                session.flush()
                rows = [
                    {
                        "feeder_id": prep.feeder_id,
                        "control_request_id": answer.control_request_id,
                        "issued_at": answer.created_at,
                        "start": start + k * STEP,
                        "duration_min": s.STEP_MIN,
                        "group_kind": kind,
                        "group_id": gid,
                        "ewh_on": ewh_on,
                        "pv_setpoint_kw": sp,
                        "pv_off": off,
                        "decision_source": answer.diagnostics.decision_source,
                    }
                    for kind, gid, k, ewh_on, sp, off in cmds
                ]
                if rows:  # Core executemany: the ORM's bulk path costs several times more per row
                    session.execute(insert(cast(Table, CommandRow.__table__)), rows)
                session.commit()
            except IntegrityError:
                session.rollback()
                again = self.prepare_control(prep.feeder_id, prep.body, prep.idempotency_key)
                if again.replay is None:
                    raise Conflict("a concurrent control request for this hour was stored first") from None
                return again.replay, True
        return answer, False

    def get_plan(self, feeder_id: str) -> s.PlanPublic:
        with self.factory() as session:
            if session.get(FeederRow, feeder_id) is None:
                raise NotFound(f"feeder {feeder_id!r} is not registered")
            row = session.scalar(
                select(ControlRequestRow)
                .where(ControlRequestRow.feeder_id == feeder_id)
                .order_by(ControlRequestRow.interval_start.desc())
                .limit(1)
            )
            if row is None:
                raise NotFound(f"no plan yet for feeder {feeder_id!r}: no control request was answered")
            return s.ControlResponse.model_validate_json(row.response_json).plan

    def list_commands(
        self,
        feeder_id: str,
        start: dt.datetime | None,
        end: dt.datetime | None,
        limit: int,
        offset: int,
    ) -> s.CommandPage:
        if not self.command_log:
            raise NotFound("this service keeps no command log (started with command_log off)")
        with self.factory() as session:
            if session.get(FeederRow, feeder_id) is None:
                raise NotFound(f"feeder {feeder_id!r} is not registered")
            cond = [CommandRow.feeder_id == feeder_id]
            if start is not None:
                cond.append(CommandRow.start >= start.astimezone(dt.UTC))
            if end is not None:
                cond.append(CommandRow.start < end.astimezone(dt.UTC))
            total = int(session.scalar(select(func.count()).select_from(CommandRow).where(*cond)) or 0)
            rows = session.scalars(
                select(CommandRow)
                .where(*cond)
                .order_by(CommandRow.start, CommandRow.group_kind, CommandRow.group_id, CommandRow.command_id)
                .limit(limit)
                .offset(offset)
            ).all()
            items = [
                s.CommandRecord(
                    command_id=r.command_id,
                    feeder_id=r.feeder_id,
                    control_request_id=r.control_request_id,
                    issued_at=r.issued_at,
                    interval_period=s.IntervalPeriod(start=r.start, duration=s.iso_duration(r.duration_min)),
                    group_kind=r.group_kind,
                    group_id=r.group_id,
                    ewh_on=r.ewh_on,
                    pv_setpoint_kw=r.pv_setpoint_kw,
                    pv_off=r.pv_off,
                    decision_source=r.decision_source,
                )
                for r in rows
            ]
        nxt = offset + len(items) if offset + len(items) < total else None
        return s.CommandPage(items=items, total=total, limit=limit, offset=offset, next_offset=nxt)
