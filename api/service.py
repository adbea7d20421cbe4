"""The service layer: one method per operation of the routes; it stores state.

Requests become controller problems and schedules become answers in :mod:`api.convert`; which schedule
an answer gives is :mod:`api.decision`'s.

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

from sqlalchemy import Table, func, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import sessionmaker

from api import schemas as s
from api.clock import STEP, local_standard, now_utc
from api.convert.problem import LastAnswer, build_problem
from api.convert.response import control_response, diagnostics
from api.db import CommandRow, ControlRequestRow, FeederRow, PriceRow
from api.decision import PreviousPlan, decide
from api.problems import Conflict, InvalidInput, NotFound, pointer
from api.settings import SolverRoute
from api.solver_runner import RunOutcome
from controller.problem import ControlProblem, SolverOptions


def _feeder_public(row: FeederRow) -> s.FeederPublic:
    cfg = json.loads(row.config_json)
    return s.FeederPublic(
        feeder_id=row.feeder_id,
        config_version=row.config_version,
        created_at=row.created_at,
        updated_at=row.updated_at,
        **cfg,
    )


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
    config: s.FeederPublic
    config_version: int
    request_sha256: str
    idempotency_key: str | None
    interval_start_utc: dt.datetime
    local_start: dt.datetime
    deadline_s: float
    problem: ControlProblem | None = None
    options: SolverOptions | None = None
    prev_plan: PreviousPlan | None = None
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
        now = now_utc()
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
            row.updated_at = now_utc()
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
        now = now_utc()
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
            cfg = _feeder_public(frow)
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
        prev = LastAnswer(json.loads(last.response_json), last.config_version) if last is not None else None
        built = build_problem(body, cfg, price_day, prev, self.route, deadline_s)
        prep.problem, prep.options, prep.prev_plan = built.problem, built.options, built.prev_plan
        prep.warnings = list(built.warnings)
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

    # ------------------------------------------------------------------------------------------ answers
    def decide(self, prep: PreparedControl, outcome: RunOutcome | None) -> s.ControlResponse:
        """Pick the schedule (optimum, incumbent, previous plan, safe rule) and build the answer."""
        problem = prep.problem
        assert problem is not None
        decision = decide(problem, outcome, prep.prev_plan)
        ids = [g.group_id for g in prep.config.ewh_groups]
        warnings = [*prep.warnings, *decision.warnings]
        diag = diagnostics(problem, decision, outcome, prep.deadline_s, warnings, ids)
        return control_response(
            feeder_id=prep.feeder_id,
            interval_start=prep.body.interval_start,
            cfg=prep.config,
            problem=problem,
            schedule=decision.schedule,
            diag=diag,
            control_request_id=uuid.uuid4().hex,
            created_at=now_utc(),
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
