"""A radial low-voltage network as the controller receives it: buses, lines, the slack bus.

:class:`RadialNetwork` holds the topology and series impedances that feeder-aware planning needs: linear
voltage-rise limits (:mod:`controller.linear_voltage`) and which buses hang on which outgoing feeder
(:attr:`RadialNetwork.feeder_of_bus`). Everything is balanced, positive sequence, per phase of a
three-phase system described by its line-to-line voltage.

Arrays (numpy, read-only once the network is built)
    ``bus_ids`` (n_bus,) int64: bus ids, the slack included.
    ``line_from``, ``line_to`` (n_line,) int64: bus ids at the ends of each line.
    ``line_r_ohm``, ``line_x_ohm`` (n_line,) float64: series resistance and reactance of the whole line [ohm].

The slack bus (``slack_bus``) is the LV busbar of the substation. Its supply is an ideal voltage source,
either at the busbar itself (``transformer_r_ohm = transformer_x_ohm = 0``, the default) or behind the
transformer's short-circuit impedance referred to the LV side. Every other bus is an *injection bus*; the
controller's per-bus arrays are in the order of :attr:`RadialNetwork.injection_bus_ids`.

:func:`validate_network` returns every problem as a :class:`~controller.errors.ValidationIssue` with its
field path (``lines[3].r_ohm``, ``buses[2]``, ``slack_bus``); building a :class:`RadialNetwork` raises
them all at once as :class:`~controller.errors.ProblemValidationError`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from controller.errors import ProblemValidationError, ValidationIssue

V_NOM_LV_V = 400.0
"""Nominal line-to-line voltage of the LV networks this controller serves [V]."""

NO_FEEDER = -1
"""Feeder number of the slack bus (it belongs to no outgoing feeder) [-]."""


def _finite(x: float) -> bool:
    return bool(np.isfinite(x))


def validate_network(
    bus_ids: Sequence[int] | np.ndarray,
    line_from: Sequence[int] | np.ndarray,
    line_to: Sequence[int] | np.ndarray,
    line_r_ohm: Sequence[float] | np.ndarray,
    line_x_ohm: Sequence[float] | np.ndarray,
    slack_bus: int,
    v_nom_v: float = V_NOM_LV_V,
    transformer_r_ohm: float = 0.0,
    transformer_x_ohm: float = 0.0,
) -> list[ValidationIssue]:
    """Check a radial network description and return every problem found.

    Checks: at least one bus; the four line arrays of one length; duplicate bus ids; a slack bus that is a
    bus of the network; a positive nominal voltage; a non-negative transformer impedance; lines to an
    unknown bus or from a bus to itself; negative, non-finite or zero (r = x = 0) line impedance; loops,
    parallel lines included (the network must be radial); buses not connected to the slack bus.

    Parameters
    ----------
    bus_ids : array_like of int
        Bus ids, the slack included, shape (n_bus,).
    line_from, line_to : array_like of int
        Bus ids at the ends of each line, shape (n_line,).
    line_r_ohm, line_x_ohm : array_like of float
        Series resistance and reactance of each whole line [ohm], shape (n_line,).
    slack_bus : int
        Id of the slack bus (the LV busbar).
    v_nom_v : float
        Nominal line-to-line voltage [V].
    transformer_r_ohm, transformer_x_ohm : float
        Short-circuit resistance and reactance of the transformer referred to the LV side [ohm].

    Returns
    -------
    list of ValidationIssue
        Empty if the network is valid. Field paths: ``buses[i]``, ``lines[k]``, ``lines[k].to_bus``,
        ``lines[k].r_ohm``, ``slack_bus``, ``v_nom_v``, ``transformer_r_ohm``.
    """
    issues: list[ValidationIssue] = []
    buses = np.asarray(bus_ids)
    cols = {
        "from_bus": np.asarray(line_from),
        "to_bus": np.asarray(line_to),
        "r_ohm": np.asarray(line_r_ohm, dtype=float),
        "x_ohm": np.asarray(line_x_ohm, dtype=float),
    }
    if buses.ndim != 1 or buses.size == 0:
        issues.append(ValidationIssue("buses", "at least one bus (the slack) is required"))
        return issues
    lengths = {name: a.shape for name, a in cols.items()}
    if any(a.ndim != 1 for a in cols.values()) or len({s[0] for s in lengths.values()}) != 1:
        issues.append(
            ValidationIssue(
                "lines", f"from_bus, to_bus, r_ohm, x_ohm must be 1-D of one length, got {lengths}"
            )
        )
        return issues

    first_row: dict[int, int] = {}
    for i, b in enumerate(buses.tolist()):
        if b in first_row:
            issues.append(
                ValidationIssue(f"buses[{i}]", f"duplicate bus id {b} (also buses[{first_row[b]}])")
            )
        else:
            first_row[b] = i
    known = set(first_row)
    if slack_bus not in known:
        issues.append(ValidationIssue("slack_bus", f"{slack_bus} is not a bus of the network"))
    if not (_finite(v_nom_v) and v_nom_v > 0):
        issues.append(ValidationIssue("v_nom_v", f"must be > 0, got {v_nom_v!r}"))
    for name, value in (("transformer_r_ohm", transformer_r_ohm), ("transformer_x_ohm", transformer_x_ohm)):
        if not (_finite(value) and value >= 0):
            issues.append(ValidationIssue(name, f"must be >= 0, got {value!r}"))

    valid_ends = np.ones(cols["r_ohm"].size, dtype=bool)
    for k in range(cols["r_ohm"].size):
        a, b = int(cols["from_bus"][k]), int(cols["to_bus"][k])
        for end, bus in (("from_bus", a), ("to_bus", b)):
            if bus not in known:
                issues.append(ValidationIssue(f"lines[{k}].{end}", f"{bus} is not a bus of the network"))
                valid_ends[k] = False
        if a == b:
            issues.append(ValidationIssue(f"lines[{k}]", f"connects bus {a} to itself"))
            valid_ends[k] = False
        r, x = float(cols["r_ohm"][k]), float(cols["x_ohm"][k])
        for name, value in (("r_ohm", r), ("x_ohm", x)):
            if not (_finite(value) and value >= 0):
                issues.append(
                    ValidationIssue(f"lines[{k}].{name}", f"must be a finite number >= 0, got {value!r}")
                )
        if r == 0 and x == 0:
            issues.append(ValidationIssue(f"lines[{k}]", "zero impedance (r_ohm = x_ohm = 0)"))

    # Loops by union-find over the lines with known ends; islands by a search from the slack bus.
    root = {b: b for b in known}

    def find(a: int) -> int:
        while root[a] != a:
            root[a] = root[root[a]]
            a = root[a]
        return a

    adjacency: dict[int, list[int]] = {b: [] for b in known}
    for k in np.flatnonzero(valid_ends).tolist():
        a, b = int(cols["from_bus"][k]), int(cols["to_bus"][k])
        ra, rb = find(a), find(b)
        if ra == rb:
            issues.append(
                ValidationIssue(f"lines[{k}]", f"closes a loop between bus {a} and bus {b} (must be radial)")
            )
        else:
            root[ra] = rb
        adjacency[a].append(b)
        adjacency[b].append(a)
    if slack_bus in known:
        seen = {slack_bus}
        queue = deque([slack_bus])
        while queue:
            a = queue.popleft()
            for b in adjacency[a]:
                if b not in seen:
                    seen.add(b)
                    queue.append(b)
        for i, b in enumerate(buses.tolist()):
            if b not in seen and first_row[b] == i:
                issues.append(ValidationIssue(f"buses[{i}]", f"bus {b} is not connected to the slack bus"))
    return issues


def assert_valid_network(
    bus_ids: Sequence[int] | np.ndarray,
    line_from: Sequence[int] | np.ndarray,
    line_to: Sequence[int] | np.ndarray,
    line_r_ohm: Sequence[float] | np.ndarray,
    line_x_ohm: Sequence[float] | np.ndarray,
    slack_bus: int,
    v_nom_v: float = V_NOM_LV_V,
    transformer_r_ohm: float = 0.0,
    transformer_x_ohm: float = 0.0,
) -> None:
    """Raise :class:`~controller.errors.ProblemValidationError` once with every issue of
    :func:`validate_network` (same arguments)."""
    issues = validate_network(
        bus_ids,
        line_from,
        line_to,
        line_r_ohm,
        line_x_ohm,
        slack_bus,
        v_nom_v,
        transformer_r_ohm,
        transformer_x_ohm,
    )
    if issues:
        raise ProblemValidationError(issues)


def _frozen(a: Sequence | np.ndarray, dtype: type) -> np.ndarray:
    out: np.ndarray = np.array(a, dtype=dtype, copy=True).reshape(-1)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class RadialNetwork:
    """A validated radial LV network (topology and series impedances).

    Attributes
    ----------
    bus_ids : numpy.ndarray
        Bus ids, the slack included, shape (n_bus,) int64.
    line_from, line_to : numpy.ndarray
        Bus ids at the ends of each line, shape (n_line,) int64; n_line = n_bus - 1. The direction does
        not matter.
    line_r_ohm, line_x_ohm : numpy.ndarray
        Series resistance and reactance of each whole line [ohm], shape (n_line,).
    slack_bus : int
        Id of the slack bus (LV busbar of the substation).
    v_nom_v : float
        Nominal line-to-line voltage [V]: the voltage base of every per-unit value.
    transformer_r_ohm, transformer_x_ohm : float
        Short-circuit resistance and reactance of the transformer referred to the LV side [ohm]; 0 (the
        default) when the busbar voltage is the fixed reference.

    Raises
    ------
    ProblemValidationError
        With every issue of :func:`validate_network`.
    """

    bus_ids: np.ndarray
    line_from: np.ndarray
    line_to: np.ndarray
    line_r_ohm: np.ndarray
    line_x_ohm: np.ndarray
    slack_bus: int
    v_nom_v: float = V_NOM_LV_V
    transformer_r_ohm: float = 0.0
    transformer_x_ohm: float = 0.0

    def __post_init__(self) -> None:
        assert_valid_network(
            self.bus_ids,
            self.line_from,
            self.line_to,
            self.line_r_ohm,
            self.line_x_ohm,
            self.slack_bus,
            self.v_nom_v,
            self.transformer_r_ohm,
            self.transformer_x_ohm,
        )
        for name, dtype in (
            ("bus_ids", np.int64),
            ("line_from", np.int64),
            ("line_to", np.int64),
            ("line_r_ohm", np.float64),
            ("line_x_ohm", np.float64),
        ):
            object.__setattr__(self, name, _frozen(getattr(self, name), dtype))
        object.__setattr__(self, "slack_bus", int(self.slack_bus))
        for name in ("v_nom_v", "transformer_r_ohm", "transformer_x_ohm"):
            object.__setattr__(self, name, float(getattr(self, name)))

    # --- sizes and orderings ---------------------------------------------------------------------------
    @property
    def n_bus(self) -> int:
        """Number of buses, slack included [-]."""
        return int(self.bus_ids.size)

    @property
    def n_line(self) -> int:
        """Number of lines [-]."""
        return int(self.line_r_ohm.size)

    @property
    def injection_bus_ids(self) -> np.ndarray:
        """Ids of the injection buses (every bus but the slack) in the controller's column order,
        shape (n_bus - 1,)."""
        return self.bus_ids[self.bus_ids != self.slack_bus]

    def injection_columns(self, bus_ids: Sequence[int] | np.ndarray) -> np.ndarray:
        """Column of each given bus in :attr:`injection_bus_ids`, shape (len(bus_ids),) int64.

        Raises
        ------
        ProblemValidationError
            If a bus is not an injection bus of the network (``bus_ids[i]``).
        """
        col = {b: j for j, b in enumerate(self.injection_bus_ids.tolist())}
        ids = np.asarray(bus_ids, dtype=np.int64).reshape(-1).tolist()
        bad = [
            ValidationIssue(f"bus_ids[{i}]", f"{b} is not an injection bus")
            for i, b in enumerate(ids)
            if b not in col
        ]
        if bad:
            raise ProblemValidationError(bad)
        return np.array([col[b] for b in ids], dtype=np.int64)

    # --- tree structure --------------------------------------------------------------------------------
    @cached_property
    def parent_line(self) -> dict[int, tuple[int, int]]:
        """Parent of every non-slack bus: ``{bus_id: (parent_bus_id, line_row)}``, breadth first from the
        slack bus."""
        adjacency: dict[int, list[tuple[int, int]]] = {b: [] for b in self.bus_ids.tolist()}
        for k, (a, b) in enumerate(zip(self.line_from.tolist(), self.line_to.tolist(), strict=True)):
            adjacency[a].append((b, k))
            adjacency[b].append((a, k))
        parent: dict[int, tuple[int, int]] = {}
        seen = {self.slack_bus}
        queue = deque([self.slack_bus])
        while queue:
            a = queue.popleft()
            for b, k in adjacency[a]:
                if b not in seen:
                    seen.add(b)
                    parent[b] = (a, k)
                    queue.append(b)
        return parent

    @cached_property
    def path_incidence(self) -> np.ndarray:
        """``A[i, k] = 1`` if line k lies on the path from the slack bus to injection bus i, shape
        (n_bus - 1, n_line) float64 (rows in :attr:`injection_bus_ids` order)."""
        a = np.zeros((self.n_bus - 1, self.n_line))
        parent = self.parent_line
        for i, b in enumerate(self.injection_bus_ids.tolist()):
            while b != self.slack_bus:
                b, k = parent[b]
                a[i, k] = 1.0
        a.setflags(write=False)
        return a

    @cached_property
    def head_lines(self) -> np.ndarray:
        """Rows of the lines that leave the slack bus, in line order: one outgoing feeder each,
        shape (n_feeder,) int64."""
        at_slack = (self.line_from == self.slack_bus) | (self.line_to == self.slack_bus)
        out = np.flatnonzero(at_slack).astype(np.int64)
        out.setflags(write=False)
        return out

    @cached_property
    def head_bus_ids(self) -> np.ndarray:
        """First bus of each outgoing feeder (the far end of its head line), in :attr:`head_lines` order,
        shape (n_feeder,) int64."""
        a, b = self.line_from[self.head_lines], self.line_to[self.head_lines]
        out = np.where(a == self.slack_bus, b, a).astype(np.int64)
        out.setflags(write=False)
        return out

    @property
    def n_feeder(self) -> int:
        """Number of outgoing feeders (lines at the slack bus) [-]."""
        return int(self.head_lines.size)

    @cached_property
    def feeder_of_bus(self) -> np.ndarray:
        """Outgoing feeder of every bus, shape (n_bus,) int64 in :attr:`bus_ids` order: feeder f is the
        one whose first line is ``lines[head_lines[f]]`` (0, 1, ... in line order at the slack bus);
        :data:`NO_FEEDER` (-1) for the slack bus."""
        head_no = {int(k): f for f, k in enumerate(self.head_lines.tolist())}
        parent = self.parent_line
        out = np.full(self.n_bus, NO_FEEDER, dtype=np.int64)
        for i, b in enumerate(self.bus_ids.tolist()):
            if b == self.slack_bus:
                continue
            while True:
                up, k = parent[b]
                if up == self.slack_bus:
                    out[i] = head_no[k]
                    break
                b = up
        out.setflags(write=False)
        return out

    def feeder_buses(self) -> tuple[np.ndarray, ...]:
        """Bus ids of each outgoing feeder, one array per feeder in :attr:`head_lines` order (bus order
        within a feeder as in :attr:`bus_ids`)."""
        return tuple(self.bus_ids[self.feeder_of_bus == f] for f in range(self.n_feeder))

    @cached_property
    def far_end_bus_ids(self) -> np.ndarray:
        """Ids of the leaves of the tree (injection buses with no bus beyond them), in :attr:`bus_ids`
        order, shape (n_leaf,)."""
        parents = {p for p, _ in self.parent_line.values()}
        out = np.array([b for b in self.injection_bus_ids.tolist() if b not in parents], dtype=np.int64)
        out.setflags(write=False)
        return out


def feeder_of_bus(network: RadialNetwork, bus_ids: Sequence[int] | np.ndarray) -> np.ndarray:
    """Outgoing feeder of each given bus (see :attr:`RadialNetwork.feeder_of_bus`), shape (len(bus_ids),)
    int64; :data:`NO_FEEDER` for the slack bus.

    Raises
    ------
    ProblemValidationError
        If a bus is not a bus of the network (``bus_ids[i]``).
    """
    row = {b: i for i, b in enumerate(network.bus_ids.tolist())}
    ids = np.asarray(bus_ids, dtype=np.int64).reshape(-1).tolist()
    bad = [
        ValidationIssue(f"bus_ids[{i}]", f"{b} is not a bus of the network")
        for i, b in enumerate(ids)
        if b not in row
    ]
    if bad:
        raise ProblemValidationError(bad)
    return network.feeder_of_bus[[row[b] for b in ids]]
