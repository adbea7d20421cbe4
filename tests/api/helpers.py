"""Schema objects of the service tests' feeder and requests (:mod:`tests.api.conftest` as pydantic models)."""

from __future__ import annotations

import datetime as dt

from api import schemas as s
from api.clock import local_standard
from api.convert.problem import BuiltProblem, LastAnswer, build_problem
from api.convert.response import control_response, diagnostics
from api.decision import Decision, decide
from api.settings import SolverRoute
from api.solver_runner import RunOutcome
from controller.problem import ControlProblem
from tests.api.conftest import PRICES, control_body, feeder_config

#: Creation time of the test feeder and of the answers built here.
CREATED = dt.datetime(2026, 6, 1, 5, tzinfo=dt.UTC)


def feeder(config_version: int = 1) -> s.FeederPublic:
    """The test feeder f1 as stored: EWH groups ewh-a, ewh-b; PV groups pv-r (ramp), pv-g (on/off)."""
    return s.FeederPublic(
        **feeder_config("f1"), config_version=config_version, created_at=CREATED, updated_at=CREATED
    )


def request(hour: int, **kw: object) -> s.ControlRequestCreate:
    """The control request of ``hour`` (standard time of the test feeder, Europe/Zurich)."""
    return s.ControlRequestCreate.model_validate(control_body(hour, **kw))


def local(body: s.ControlRequestCreate) -> dt.datetime:
    """The request's start in the test feeder's standard time."""
    return local_standard(body.interval_start, "Europe/Zurich")


def built(
    body: s.ControlRequestCreate,
    price_day: list[float] | None = PRICES,
    last: LastAnswer | None = None,
    config_version: int = 1,
    route: SolverRoute = "fast",
    deadline_s: float = 5.0,
) -> BuiltProblem:
    """``body`` converted for the test feeder."""
    return build_problem(body, feeder(config_version), price_day, last, route, deadline_s)


def problem_of(hour: int) -> ControlProblem:
    """The controller problem of the test request of ``hour``."""
    return built(request(hour)).problem


def answer(
    hour: int,
    decision: Decision | None = None,
    outcome: RunOutcome | None = None,
    control_request_id: str = "rid",
    body: s.ControlRequestCreate | None = None,
    pv_shed_mode: s.PvShedMode = "planned",
) -> s.ControlResponse:
    """The test feeder's answer to the request of ``hour`` (default: solver not run, the safe rule), or to
    ``body`` where given."""
    body = body if body is not None else request(hour)
    p = built(body).problem
    decision = decision if decision is not None else decide(p, None, None)
    return control_response(
        feeder_id="f1",
        interval_start=body.interval_start,
        cfg=feeder(),
        problem=p,
        schedule=decision.schedule,
        diag=diagnostics(p, decision, outcome, 5.0, [], ["ewh-a", "ewh-b"]),
        control_request_id=control_request_id,
        created_at=CREATED,
        pv_shed_mode=pv_shed_mode,
    )
