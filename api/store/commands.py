"""The audit log of issued commands: one row per group and 10-minute step of every answered hour."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import cast

from sqlalchemy import Table, func, insert, select
from sqlalchemy.orm import Session

from api import schemas as s
from api.clock import STEP
from api.db import CommandRow


@dataclass(frozen=True)
class CommandStep:
    """One group's command in one step: ``ewh_on`` for EWH groups, the set-point [kW] and off for PV."""

    group_kind: s.GroupKind
    group_id: str
    step: int
    ewh_on: bool | None
    pv_setpoint_kw: float | None
    pv_off: bool | None


def command_steps(commands: s.CommandSet) -> list[CommandStep]:
    """Every group's command per step of ``commands`` (EWH groups first, then PV groups)."""
    out = [CommandStep("ewh", c.group_id, k, v, None, None) for c in commands.ewh for k, v in enumerate(c.on)]
    for pc in commands.pv:
        for k, (sp, off) in enumerate(zip(pc.setpoint_kw, pc.off, strict=True)):
            out.append(CommandStep("pv", pc.group_id, k, None, sp, off))
    return out


def command_record(row: CommandRow) -> s.CommandRecord:
    """The logged command as the API shows it."""
    return s.CommandRecord(
        command_id=row.command_id,
        feeder_id=row.feeder_id,
        control_request_id=row.control_request_id,
        issued_at=row.issued_at,
        interval_period=s.IntervalPeriod(start=row.start, duration=s.iso_duration(row.duration_min)),
        group_kind=cast(s.GroupKind, row.group_kind),
        group_id=row.group_id,
        ewh_on=row.ewh_on,
        pv_setpoint_kw=row.pv_setpoint_kw,
        pv_off=row.pv_off,
        decision_source=cast(s.DecisionSource, row.decision_source),
    )


class CommandStore:
    """The commands table within one session."""

    def __init__(self, session: Session) -> None:
        self.session = session

    def add(
        self, answer: s.ControlResponse, interval_start_utc: dt.datetime, steps: list[CommandStep]
    ) -> None:
        """Log ``steps`` of ``answer`` (step 0 starting at ``interval_start_utc``), not yet committed."""
        rows = [
            {
                "feeder_id": answer.feeder_id,
                "control_request_id": answer.control_request_id,
                "issued_at": answer.created_at,
                "start": interval_start_utc + c.step * STEP,
                "duration_min": s.STEP_MIN,
                "group_kind": c.group_kind,
                "group_id": c.group_id,
                "ewh_on": c.ewh_on,
                "pv_setpoint_kw": c.pv_setpoint_kw,
                "pv_off": c.pv_off,
                "decision_source": answer.diagnostics.decision_source,
            }
            for c in steps
        ]
        if rows:  # Core executemany: the ORM's bulk path costs several times more per row
            self.session.execute(insert(cast(Table, CommandRow.__table__)), rows)

    def page(
        self, feeder_id: str, start: dt.datetime | None, end: dt.datetime | None, limit: int, offset: int
    ) -> tuple[list[CommandRow], int]:
        """``(rows, total)``: up to ``limit`` commands from ``offset`` with step start in [start, end).

        Ordered by step start, group kind, group id and id; ``None`` leaves that side open.
        """
        cond = [CommandRow.feeder_id == feeder_id]
        if start is not None:
            cond.append(CommandRow.start >= start.astimezone(dt.UTC))
        if end is not None:
            cond.append(CommandRow.start < end.astimezone(dt.UTC))
        total = int(self.session.scalar(select(func.count()).select_from(CommandRow).where(*cond)) or 0)
        rows = self.session.scalars(
            select(CommandRow)
            .where(*cond)
            .order_by(CommandRow.start, CommandRow.group_kind, CommandRow.group_id, CommandRow.command_id)
            .limit(limit)
            .offset(offset)
        ).all()
        return list(rows), total
