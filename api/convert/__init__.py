"""Conversion between the API's pydantic schemas and the controller's dataclasses (pure, no storage).

- :mod:`api.convert.problem`: a control request and its feeder's configuration to a
  :class:`controller.problem.ControlProblem` and :class:`controller.problem.SolverOptions`.
- :mod:`api.convert.response`: a :class:`controller.result.Schedule` (and the solve behind it) to a
  :class:`api.schemas.ControlResponse`.
"""
