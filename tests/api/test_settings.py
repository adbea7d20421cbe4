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
