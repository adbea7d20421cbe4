"""api.settings: the solver routes a service may be started with are the controller's."""

from __future__ import annotations

import typing

import pytest
from pydantic import ValidationError

from api.settings import Settings, SolverRoute
from controller.solve import ROUTES


def test_solver_routes_are_the_controllers():
    assert typing.get_args(SolverRoute) == ROUTES


def test_an_unknown_route_is_refused_at_start_up(monkeypatch):
    monkeypatch.setenv("PVDR_SOLVER_ROUTE", "gurobi")
    with pytest.raises(ValidationError, match="solver_route"):
        Settings()


def test_no_work_limit_by_default(monkeypatch):
    monkeypatch.delenv("PVDR_SOLVER_MIP_MAX_NODES", raising=False)
    assert Settings().solver_mip_max_nodes is None


def test_the_work_limit_is_read_from_the_environment(monkeypatch):
    monkeypatch.setenv("PVDR_SOLVER_MIP_MAX_NODES", "300")
    assert Settings().solver_mip_max_nodes == 300


@pytest.mark.parametrize("value", ["0", "-5", "2.5", "many"])
def test_a_bad_work_limit_is_refused_at_start_up(monkeypatch, value):
    monkeypatch.setenv("PVDR_SOLVER_MIP_MAX_NODES", value)
    with pytest.raises(ValidationError, match="solver_mip_max_nodes"):
        Settings()


def test_serve_keeps_idle_connections_longer_than_a_pooling_client(monkeypatch, tmp_path):
    """uvicorn's own default (5 s) closes idle connections while pooling clients and load balancers
    (60 s) still reuse them, losing the request sent at that moment; ``pvdr serve`` passes the setting."""
    import sys

    import uvicorn

    from api import cli

    seen: dict[str, object] = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: seen.update(kw))
    monkeypatch.setenv("PVDR_DATABASE_URL", f"sqlite:///{tmp_path / 'k.sqlite'}")
    before = sys.getswitchinterval()
    try:
        cli.serve(host="127.0.0.1", port=1)
        assert seen["timeout_keep_alive"] == 75
        monkeypatch.setenv("PVDR_KEEP_ALIVE_S", "120")
        cli.serve(host="127.0.0.1", port=1)
        assert seen["timeout_keep_alive"] == 120
        assert sys.getswitchinterval() == pytest.approx(cli.GIL_SWITCH_INTERVAL_S)
    finally:
        sys.setswitchinterval(before)
