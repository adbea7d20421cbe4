"""Exception tree of the plant simulator.

::

    PlantSimError
    ├── DataValidationError     input data (file, column, problem); carries every issue found
    ├── FeederValidationError   feeder description (bus, line, problem); carries every issue found
    ├── PowerFlowError          (plant_sim.grid.powerflow) a snapshot did not converge or its input was
    │                           rejected
    └── SimbenchError           (plant_sim.inputs.simbench_case) an unknown SimBench code, a grid without
                                profiles, or no simbench package
"""

from __future__ import annotations

from dataclasses import dataclass


class PlantSimError(Exception):
    """Base class of every error raised by :mod:`plant_sim`."""


@dataclass(frozen=True)
class DataIssue:
    """One problem in an input file: where (file, column) and what."""

    file: str
    column: str
    problem: str

    def __str__(self) -> str:
        col = f", column {self.column!r}" if self.column else ""
        return f"{self.file}{col}: {self.problem}"


class DataValidationError(PlantSimError, ValueError):
    """Raised once with every :class:`DataIssue` found."""

    def __init__(self, issues: list[DataIssue]):
        self.issues = list(issues)
        super().__init__("; ".join(str(i) for i in self.issues) or "invalid data")


@dataclass(frozen=True)
class FeederIssue:
    """One problem in a feeder description: which element and what."""

    element: str
    problem: str

    def __str__(self) -> str:
        return f"{self.element}: {self.problem}"


class FeederValidationError(PlantSimError, ValueError):
    """Raised once with every :class:`FeederIssue` found."""

    def __init__(self, issues: list[FeederIssue]):
        self.issues = list(issues)
        super().__init__("; ".join(str(i) for i in self.issues) or "invalid feeder")
