"""The service's one settings class, read from ``PVDR_*`` environment variables and validated at start-up."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

#: The controller's solver routes (:data:`controller.solve.ROUTES`).
SolverRoute = Literal["fast", "highs", "pyomo"]


class Settings(BaseSettings):
    """Configuration of the controller service.

    Every field can be set through the environment, e.g. ``PVDR_DATABASE_URL=postgresql+psycopg://...``.

    Attributes
    ----------
    database_url : any SQLAlchemy URL; default an SQLite file in the working directory.
    auto_migrate : apply the alembic migrations when the app is created.
    deadline_default_s : answer deadline of a control request when the request does not give one [s].
    deadline_max_s : largest deadline a request may ask for [s].
    solver_time_fraction : share of the time left to the deadline when a solve starts (after queueing)
        that the solver gets as its time limit [-].
    solver_route : :class:`controller.problem.SolverOptions` route (:data:`SolverRoute`).
    solver_mip_max_nodes : work limit of every solve, :class:`controller.problem.SolverOptions`
        ``mip_max_nodes`` [branch-and-bound nodes per HiGHS MIP run]: at the limit the answer is the
        incumbent, the same on any machine. ``None`` (default): no work limit, the deadline alone stops
        a solve. The reproduction sets it so that its numbers do not depend on the machine's speed.
    solver_executor : ``"process"`` (a spawn process pool: parallel solves) or ``"thread"``.
    solver_workers : size of the solver pool.
    command_log : keep the per-step audit log of issued commands (``GET .../commands``); in-process
        simulations that never read it switch it off (it is most of the cost of storing an answer).
    max_body_bytes : largest request body accepted; larger bodies get 413 [bytes].
    log_level : level of the ``pvdr.api`` JSON logger.
    keep_alive_s : how long an idle HTTP connection stays open [s]. Longer than a load balancer's or a
        pooling client's idle timeout (usually 60 s), so the client, not the service, closes idle
        connections: a request sent on a connection the service closes at that moment is lost.
    """

    model_config = SettingsConfigDict(env_prefix="PVDR_", extra="forbid", validate_default=True)

    database_url: str = Field(default="sqlite:///pvdr.sqlite", min_length=1)
    auto_migrate: bool = True
    deadline_default_s: float = Field(default=5.0, gt=0.0, le=600.0)
    deadline_max_s: float = Field(default=60.0, gt=0.0, le=3600.0)
    solver_time_fraction: float = Field(default=0.7, gt=0.0, le=1.0)
    solver_route: SolverRoute = "fast"
    solver_mip_max_nodes: int | None = Field(default=None, ge=1, le=1_000_000_000)
    solver_executor: Literal["process", "thread"] = "process"
    solver_workers: int = Field(default=2, ge=1, le=64)
    command_log: bool = True
    max_body_bytes: int = Field(default=1_000_000, ge=1024)
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "INFO"
    keep_alive_s: float = Field(default=75.0, gt=0.0, le=3600.0)

    @model_validator(mode="after")
    def _deadlines_ordered(self) -> Settings:
        if self.deadline_default_s > self.deadline_max_s:
            raise ValueError(
                f"deadline_default_s ({self.deadline_default_s:g}) exceeds "
                f"deadline_max_s ({self.deadline_max_s:g})"
            )
        return self
