"""The service layer: one method per operation of the routes, over storage, conversion and decision.

- storage per resource: :mod:`api.store` (the caller's session, so one method is one transaction);
- request to problem, schedule to answer: :mod:`api.convert`;
- replay and conflict rules of repeated requests: :mod:`api.idempotency`;
- which schedule to answer with: :mod:`api.decision`.

Raises :class:`api.problems.ServiceError` subclasses (rendered as problem+json by ``api.main``), never
``HTTPException``. Every check happens before anything is written or solved, so bad input neither reaches
the solver nor changes stored state.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import threading
import uuid
from dataclasses import dataclass, field, replace

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from api import schemas as s
from api.clock import local_standard, now_utc
from api.convert.network import check_feeder_network
from api.convert.problem import LastAnswer, build_problem, check_request, horizon
from api.convert.response import control_response, diagnostics
from api.db import ControlClaimRow, ControlRequestRow
from api.decision import PreviousPlan, decide
from api.idempotency import check_hour_reuse, check_key_reuse, check_order, request_sha256
from api.problems import Conflict, InvalidInput, NotFound, pointer
from api.settings import SolverRoute
from api.solver_runner import RunOutcome
from api.store.claims import ControlClaimStore
from api.store.commands import CommandStore, command_record, command_steps
from api.store.control_requests import ControlRequestStore
from api.store.feeders import FeederStore, feeder_public
from api.store.prices import PriceStore
from controller.problem import ControlProblem, SolverOptions


def _next_offset(offset: int, n_items: int, total: int) -> int | None:
    """Offset of the page after one of ``n_items`` items from ``offset``, ``None`` at the end."""
    return offset + n_items if offset + n_items < total else None


@dataclass
class PreparedControl:
    """A validated control request, ready to solve (or a stored answer to replay).

    Attributes
    ----------
    local_start : the hour's start in the feeder's standard time.
    deadline_s : answer deadline [s].
    problem, options : what to solve and how (``None`` for a replay).
    prev_plan : the previous plan's heater states for the fallback (same configuration and day).
    warnings : set when the solver cannot run (no prices stored for the day).
    replay : the stored answer of the same request.
    """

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
    """Feeder configuration, prices, control requests, plans and the command audit log.

    Parameters
    ----------
    factory : sessions of the service's database.
    deadline_default_s, deadline_max_s : a request's answer deadline when it gives none, and the
        largest it may ask for [s].
    route : the solver route of every solve.
    command_log : keep the per-step audit log of issued commands.
    mip_max_nodes : work limit of every solve (:class:`controller.problem.SolverOptions`) [nodes];
        ``None``: none, the deadline alone limits a solve.
    """

    def __init__(
        self,
        factory: sessionmaker[Session],
        deadline_default_s: float,
        deadline_max_s: float,
        route: SolverRoute,
        command_log: bool = True,
        mip_max_nodes: int | None = None,
    ):
        self.factory = factory
        self.mip_max_nodes = mip_max_nodes
        self.command_log = command_log
        self.deadline_default_s = deadline_default_s
        self.deadline_max_s = deadline_max_s
        self.route: SolverRoute = route
        # SQLite allows one writer: serialising writes here avoids its busy-wait back-off under load.
        # Elsewhere the database's unique constraints settle races, also between service processes.
        bind = factory.kw.get("bind")
        sqlite = bind is not None and bind.dialect.name == "sqlite"
        self._write_lock: contextlib.AbstractContextManager[object] = (
            threading.Lock() if sqlite else contextlib.nullcontext()
        )

    # ------------------------------------------------------------------------------------------ feeders
    def create_feeder(self, body: s.FeederCreate) -> s.FeederPublic:
        check_feeder_network(body)
        now = now_utc()
        with self.factory() as session:
            row = FeederStore(session).add(body, now)
            try:
                session.commit()
            except IntegrityError as exc:
                raise Conflict(f"feeder {body.feeder_id!r} already exists") from exc
            return feeder_public(row)

    def update_feeder(self, feeder_id: str, body: s.FeederUpdate) -> s.FeederPublic:
        check_feeder_network(body)
        with self.factory() as session, session.begin():
            return feeder_public(FeederStore(session).replace(feeder_id, body, now_utc()))

    def get_feeder(self, feeder_id: str) -> s.FeederPublic:
        with self.factory() as session:
            return feeder_public(FeederStore(session).require(feeder_id))

    def list_feeders(self, allowed: frozenset[str] | None, limit: int, offset: int) -> s.FeederPage:
        with self.factory() as session:
            rows, total = FeederStore(session).page(allowed, limit, offset)
            items = [feeder_public(r) for r in rows]
        nxt = _next_offset(offset, len(items), total)
        return s.FeederPage(items=items, total=total, limit=limit, offset=offset, next_offset=nxt)

    # ------------------------------------------------------------------------------------------ prices
    def put_prices(self, feeder_id: str, day: dt.date, body: s.PricesPut) -> s.PricesPublic:
        now = now_utc()
        with self.factory() as session, session.begin():
            FeederStore(session).require(feeder_id)
            PriceStore(session).put(feeder_id, day, body.price_eur_per_mwh, now)
        return s.PricesPublic(
            feeder_id=feeder_id, date=day, updated_at=now, price_eur_per_mwh=body.price_eur_per_mwh
        )

    def get_prices(self, feeder_id: str, day: dt.date) -> s.PricesPublic:
        with self.factory() as session:
            FeederStore(session).require(feeder_id)
            row = PriceStore(session).require(feeder_id, day)
            return s.PricesPublic(
                feeder_id=feeder_id,
                date=day,
                updated_at=row.updated_at,
                price_eur_per_mwh=json.loads(row.price_json),
            )

    # ------------------------------------------------------------------------------------------ control
    def _deadline_s(self, body: s.ControlRequestCreate) -> float:
        """The request's answer deadline [s]; :class:`api.problems.InvalidInput` above the maximum."""
        deadline_s = body.deadline_s if body.deadline_s is not None else self.deadline_default_s
        if deadline_s > self.deadline_max_s:
            raise InvalidInput(
                "deadline too long",
                [(pointer(["deadline_s"]), f"must be <= {self.deadline_max_s:g} s, got {deadline_s:g}")],
            )
        return deadline_s

    def prepare_control(
        self, feeder_id: str, body: s.ControlRequestCreate, idempotency_key: str | None
    ) -> PreparedControl:
        """Validate against the feeder, decide replay / conflict, and build the controller problem."""
        digest = request_sha256(body)
        start_utc = body.interval_start.astimezone(dt.UTC)
        deadline_s = self._deadline_s(body)
        with self.factory() as session:
            feeder = feeder_public(FeederStore(session).require(feeder_id))
            local = local_standard(body.interval_start, feeder.timezone)
            prep = PreparedControl(
                feeder_id=feeder_id,
                body=body,
                config=feeder,
                config_version=feeder.config_version,
                request_sha256=digest,
                idempotency_key=idempotency_key,
                interval_start_utc=start_utc,
                local_start=local,
                deadline_s=deadline_s,
            )
            answers = ControlRequestStore(session)
            by_key = answers.by_key(feeder_id, idempotency_key) if idempotency_key is not None else None
            stored = by_key or answers.by_hour(feeder_id, start_utc)
            series = None
            if stored is None or stored.request_sha256 != digest:  # misfits are 422 before any 409
                series = check_request(feeder_id, body, feeder, local, horizon(local, feeder.timezone)[1])
            if by_key is not None and idempotency_key is not None:
                check_key_reuse(by_key.request_sha256, digest, idempotency_key)
            elif stored is not None:
                check_hour_reuse(stored.request_sha256, digest, start_utc, stored.control_request_id)
            if stored is not None:  # same content, so the same hour
                prep.replay = s.ControlResponse.model_validate_json(stored.response_json)
                return prep
            row = answers.latest(feeder_id)
            price_day = PriceStore(session).day_eur_per_mwh(feeder_id, local.date())
        check_order(row.interval_start if row is not None else None, start_utc)
        last = LastAnswer(json.loads(row.response_json), row.config_version) if row is not None else None
        built = build_problem(body, feeder, price_day, last, self.route, deadline_s, series)
        options = built.options
        if self.mip_max_nodes is not None:
            options = replace(options, mip_max_nodes=self.mip_max_nodes)
        prep.problem, prep.options, prep.prev_plan = built.problem, options, built.prev_plan
        prep.warnings = list(built.warnings)
        return prep

    # ------------------------------------------------------------------------------------------ claims
    def claim_control(self, prep: PreparedControl, expires_at: dt.datetime) -> str | None:
        """Claim the request's hour for solving until ``expires_at`` (UTC); the claim id, or ``None`` when
        another request (in this or another service process) holds a live claim on it or the hour has
        been answered since ``prep`` was made (the caller prepares again and replays)."""
        claim_id = uuid.uuid4().hex
        row = ControlClaimRow(
            feeder_id=prep.feeder_id,
            interval_start=prep.interval_start_utc,
            claim_id=claim_id,
            request_sha256=prep.request_sha256,
            expires_at=expires_at,
        )
        with self._write_lock, self.factory() as session:
            claims = ControlClaimStore(session)
            if not claims.take(row, now_utc()):
                return None
            # an answer stored (and its claim cleared) between the caller's look and this claim: replay it
            if ControlRequestStore(session).by_hour(prep.feeder_id, prep.interval_start_utc) is not None:
                claims.release(prep.feeder_id, prep.interval_start_utc, claim_id)
                return None
            return claim_id

    def release_claim(self, prep: PreparedControl, claim_id: str) -> None:
        """Give up a claim without an answer (the request failed), so a twin need not wait for it."""
        with self._write_lock, self.factory() as session:
            ControlClaimStore(session).release(prep.feeder_id, prep.interval_start_utc, claim_id)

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
            pv_shed_mode=prep.body.pv_shed_mode,
        )

    def store_control(
        self, prep: PreparedControl, answer: s.ControlResponse
    ) -> tuple[s.ControlResponse, bool]:
        """Store the answer and its commands; ``(answer, replayed)``: a concurrent twin may have won.

        The twin may be in another service process: the loser's insert fails on a unique constraint of
        ``control_requests`` (hour or Idempotency-Key), its transaction is rolled back whole, and it
        answers with the winner's stored answer.
        """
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
        steps = command_steps(answer.commands) if self.command_log else []
        with self._write_lock, self.factory() as session:
            try:
                ControlRequestStore(session).add(row)
                CommandStore(session).add(answer, prep.interval_start_utc, steps)
                ControlClaimStore(session).clear_hour(prep.feeder_id, prep.interval_start_utc)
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
            FeederStore(session).require(feeder_id)
            row = ControlRequestStore(session).latest(feeder_id)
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
            FeederStore(session).require(feeder_id)
            rows, total = CommandStore(session).page(feeder_id, start, end, limit, offset)
            items = [command_record(r) for r in rows]
        nxt = _next_offset(offset, len(items), total)
        return s.CommandPage(items=items, total=total, limit=limit, offset=offset, next_offset=nxt)
