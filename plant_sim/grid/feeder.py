"""Radial low-voltage feeder model: buses and lines as numpy structured arrays.

A :class:`Feeder` holds two structured arrays in the style of power-grid-model, one row per element:

``bus`` (:data:`BUS_DTYPE`)
    ``id`` (int64), ``name`` (str), ``u_rated_v`` [V, line-to-line], ``households`` (int),
    ``has_ewh`` (bool, one electric water heater serving the bus's households), ``pv_share`` [-]
    (the bus's share of the feeder's PV capacity; the shares of all buses sum to 1, or are all 0).
``line`` (:data:`LINE_DTYPE`)
    ``id`` (int64), ``from_bus``, ``to_bus`` (bus ids), ``r_ohm``, ``x_ohm`` [ohm] (series,
    positive sequence, whole line), ``c_nf`` [nF] (shunt capacitance, whole line), ``i_max_a`` [A],
    ``length_km`` [km], ``cable_type`` (catalogue name, or ``""`` when r/x were given directly).

One bus is the slack (the LV busbar of the substation, held at ``v_slack_pu``; the transformers are not
modelled). Every other bus is an *injection bus*: the power flow takes one column of ``p_kw``/``q_kvar``
per injection bus, in the order of :attr:`Feeder.load_bus_ids`.

A feeder is validated when it is built and keeps read-only copies of its arrays. :func:`validate_feeder`
returns every problem found as a :class:`~plant_sim.errors.FeederIssue` and :func:`assert_valid_feeder`
raises them all at once.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from plant_sim.errors import FeederIssue, FeederValidationError

BUS_DTYPE = np.dtype(
    [
        ("id", np.int64),
        ("name", "U32"),
        ("u_rated_v", np.float64),
        ("households", np.int32),
        ("has_ewh", np.bool_),
        ("pv_share", np.float64),
    ]
)
"""Structured dtype of :attr:`Feeder.bus`."""

LINE_DTYPE = np.dtype(
    [
        ("id", np.int64),
        ("from_bus", np.int64),
        ("to_bus", np.int64),
        ("r_ohm", np.float64),
        ("x_ohm", np.float64),
        ("c_nf", np.float64),
        ("i_max_a", np.float64),
        ("length_km", np.float64),
        ("cable_type", "U32"),
    ]
)
"""Structured dtype of :attr:`Feeder.line`."""

DEFAULT_V_SLACK_PU = 1.01
"""Busbar voltage of the reference system (paper II.A) [p.u.]."""

REFERENCE_P_MAX_KW = 220.0
"""Import limit of the reference system, the paper's yearly peak [kW]."""


def empty_buses(n: int) -> np.ndarray:
    """Return ``n`` zero-initialised bus rows of :data:`BUS_DTYPE`."""
    return np.zeros(n, dtype=BUS_DTYPE)


def empty_lines(n: int) -> np.ndarray:
    """Return ``n`` zero-initialised line rows of :data:`LINE_DTYPE`."""
    return np.zeros(n, dtype=LINE_DTYPE)


def _bus_label(bus_id: object) -> str:
    return f"bus {bus_id}"


def _line_label(line_id: object) -> str:
    return f"line {line_id}"


def validate_feeder(
    bus: np.ndarray, line: np.ndarray, slack_bus: int | None, v_slack_pu: float = DEFAULT_V_SLACK_PU
) -> list[FeederIssue]:
    """Check a radial feeder description and return every problem found.

    Checks: duplicate bus and line ids, missing or unknown slack bus, non-positive slack voltage,
    non-positive or differing rated voltages, negative households or PV shares, lines to unknown buses
    or from a bus to itself, zero or negative impedance, non-positive length or current rating,
    loops (the feeder must be radial) and buses not connected to the slack.

    Parameters
    ----------
    bus : numpy.ndarray
        Bus rows, :data:`BUS_DTYPE`, shape (n_bus,).
    line : numpy.ndarray
        Line rows, :data:`LINE_DTYPE`, shape (n_line,).
    slack_bus : int or None
        Id of the slack bus (the busbar); ``None`` if the description has none.
    v_slack_pu : float
        Slack voltage [p.u.].

    Returns
    -------
    list of FeederIssue
        Empty if the feeder is valid.
    """
    issues: list[FeederIssue] = []
    if bus.dtype != BUS_DTYPE or line.dtype != LINE_DTYPE:
        return [FeederIssue("feeder", "bus/line arrays must have BUS_DTYPE/LINE_DTYPE")]
    if bus.size == 0:
        issues.append(FeederIssue("feeder", "no buses"))
    ids, counts = np.unique(bus["id"], return_counts=True)
    for dup in ids[counts > 1]:
        issues.append(FeederIssue(_bus_label(dup), f"duplicate bus id ({counts[ids == dup][0]} times)"))
    lids, lcounts = np.unique(line["id"], return_counts=True)
    for dup in lids[lcounts > 1]:
        issues.append(FeederIssue(_line_label(dup), f"duplicate line id ({lcounts[lids == dup][0]} times)"))
    known = set(bus["id"].tolist())
    if slack_bus is None:
        issues.append(FeederIssue("slack", "missing slack bus"))
    elif slack_bus not in known:
        issues.append(FeederIssue("slack", f"slack bus {slack_bus} is not a bus of the feeder"))
    if not (np.isfinite(v_slack_pu) and v_slack_pu > 0):
        issues.append(FeederIssue("slack", f"slack voltage must be positive, got {v_slack_pu}"))

    for b in bus:
        label = _bus_label(b["id"])
        if not (np.isfinite(b["u_rated_v"]) and b["u_rated_v"] > 0):
            issues.append(FeederIssue(label, f"rated voltage must be positive, got {b['u_rated_v']} V"))
        if b["households"] < 0:
            issues.append(FeederIssue(label, f"negative number of households ({b['households']})"))
        if not (np.isfinite(b["pv_share"]) and b["pv_share"] >= 0):
            issues.append(FeederIssue(label, f"PV share must be >= 0, got {b['pv_share']}"))
    u_rated = np.unique(bus["u_rated_v"])
    if u_rated.size > 1:
        issues.append(
            FeederIssue("feeder", f"all buses must share one rated voltage (no transformers), got {u_rated}")
        )
    share_sum = float(bus["pv_share"].sum()) if bus.size else 0.0
    if share_sum > 0 and abs(share_sum - 1.0) > 1e-6:
        issues.append(FeederIssue("feeder", f"PV shares must sum to 1 (or all be 0), got {share_sum:.6g}"))

    for ln in line:
        label = _line_label(ln["id"])
        for end in ("from_bus", "to_bus"):
            if int(ln[end]) not in known:
                issues.append(FeederIssue(label, f"{end} {ln[end]} is not a bus of the feeder"))
        if ln["from_bus"] == ln["to_bus"]:
            issues.append(FeederIssue(label, f"connects bus {ln['from_bus']} to itself"))
        r, x = float(ln["r_ohm"]), float(ln["x_ohm"])
        if not (np.isfinite(r) and np.isfinite(x)) or r < 0 or x < 0 or (r == 0 and x == 0):
            issues.append(FeederIssue(label, f"zero or negative impedance (r={r} ohm, x={x} ohm)"))
        if not (np.isfinite(ln["c_nf"]) and ln["c_nf"] >= 0):
            issues.append(FeederIssue(label, f"negative capacitance ({ln['c_nf']} nF)"))
        if not (np.isfinite(ln["length_km"]) and ln["length_km"] > 0):
            issues.append(FeederIssue(label, f"length must be positive, got {ln['length_km']} km"))
        if not (ln["i_max_a"] > 0):
            issues.append(FeederIssue(label, f"current rating must be positive, got {ln['i_max_a']} A"))

    # Topology: union-find over valid lines finds loops; a search from the slack finds islands.
    parent = {b: b for b in known}

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    adjacency: dict[int, list[int]] = {b: [] for b in known}
    for ln in line:
        a, b = int(ln["from_bus"]), int(ln["to_bus"])
        if a not in known or b not in known or a == b:
            continue
        ra, rb = find(a), find(b)
        if ra == rb:
            issues.append(
                FeederIssue(
                    _line_label(ln["id"]), f"closes a loop between bus {a} and bus {b} (must be radial)"
                )
            )
        else:
            parent[ra] = rb
        adjacency[a].append(b)
        adjacency[b].append(a)
    if slack_bus is not None and slack_bus in known:
        seen = {slack_bus}
        queue = deque([slack_bus])
        while queue:
            a = queue.popleft()
            for b in adjacency[a]:
                if b not in seen:
                    seen.add(b)
                    queue.append(b)
        for b in bus["id"].tolist():
            if b not in seen:
                issues.append(FeederIssue(_bus_label(b), "not connected to the slack bus"))
                seen.add(b)
    return issues


def assert_valid_feeder(
    bus: np.ndarray, line: np.ndarray, slack_bus: int | None, v_slack_pu: float = DEFAULT_V_SLACK_PU
) -> None:
    """Raise :class:`~plant_sim.errors.FeederValidationError` with every issue of :func:`validate_feeder`."""
    issues = validate_feeder(bus, line, slack_bus, v_slack_pu)
    if issues:
        raise FeederValidationError(issues)


@dataclass(frozen=True, eq=False)
class Feeder:
    """A validated radial LV feeder.

    Attributes
    ----------
    name : str
        Free text.
    bus : numpy.ndarray
        Bus rows, :data:`BUS_DTYPE`, shape (n_bus,), slack included.
    line : numpy.ndarray
        Line rows, :data:`LINE_DTYPE`, shape (n_line,), n_line = n_bus - 1.
    slack_bus : int
        Id of the slack bus (busbar).
    v_slack_pu : float
        Fixed busbar voltage [p.u.].
    f_hz : float
        System frequency [Hz].
    meta : dict
        Free-form provenance (e.g. the calibration of the reference feeder).
    """

    name: str
    bus: np.ndarray
    line: np.ndarray
    slack_bus: int
    v_slack_pu: float = DEFAULT_V_SLACK_PU
    f_hz: float = 50.0
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        assert_valid_feeder(self.bus, self.line, self.slack_bus, self.v_slack_pu)
        for name in ("bus", "line"):
            arr = getattr(self, name).copy()  # own copy: the caller's arrays stay writable
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    # --- sizes and orderings -------------------------------------------------------------------------
    @property
    def n_bus(self) -> int:
        """Number of buses, slack included."""
        return int(self.bus.size)

    @property
    def n_line(self) -> int:
        """Number of lines."""
        return int(self.line.size)

    @property
    def u_rated_v(self) -> float:
        """Rated (line-to-line) voltage [V]."""
        return float(self.bus["u_rated_v"][0])

    @property
    def load_mask(self) -> np.ndarray:
        """Boolean mask over :attr:`bus`: True for injection (non-slack) buses, shape (n_bus,)."""
        return self.bus["id"] != self.slack_bus

    @property
    def load_bus_ids(self) -> np.ndarray:
        """Ids of the injection buses (every bus but the slack) in column order, shape (n_load_bus,)."""
        return self.bus["id"][self.load_mask]

    @property
    def n_load_bus(self) -> int:
        """Number of injection buses (columns of ``p_kw``)."""
        return self.n_bus - 1

    @property
    def households(self) -> np.ndarray:
        """Households per injection bus, shape (n_load_bus,)."""
        return self.bus["households"][self.load_mask].astype(np.int64)

    @property
    def has_ewh(self) -> np.ndarray:
        """EWH present per injection bus, shape (n_load_bus,)."""
        return self.bus["has_ewh"][self.load_mask]

    @property
    def pv_share(self) -> np.ndarray:
        """Share of the feeder's PV capacity per injection bus [-], shape (n_load_bus,)."""
        return self.bus["pv_share"][self.load_mask]

    def pv_kwp(self, kwp_total: float) -> np.ndarray:
        """PV per injection bus [kWp], shape (n_load_bus,): ``kwp_total`` [kWp] split by :attr:`pv_share`."""
        return kwp_total * self.pv_share

    @property
    def p_max_kw(self) -> float:
        """The transformer's import limit [kW]: its rating in ``meta["transformer"]["sn_kva"]`` (an imported
        net's, unity power factor), else the reference system's :data:`REFERENCE_P_MAX_KW`."""
        rating = self.meta.get("transformer", {}).get("sn_kva")
        return float(rating) if rating else REFERENCE_P_MAX_KW

    def pv_kwp_per_bus(self, kwp_per_household: float) -> np.ndarray:
        """PV per injection bus [kWp], shape (n_load_bus,), for ``kwp_per_household`` [kWp] on average.

        The feeder's total is ``kwp_per_household`` times all its households. Where :attr:`pv_share`
        follows the households (even PV, the reference) each bus gets ``kwp_per_household`` times its
        households; otherwise (PV concentrated on some buses) the total is split by :attr:`pv_share`, as in
        the DACHCZ study.
        """
        hh = self.households.astype(float)
        total = float(hh.sum())
        if total > 0 and np.allclose(self.pv_share, hh / total, rtol=1e-9, atol=1e-12):
            return kwp_per_household * hh * (self.pv_share > 0)
        return self.pv_kwp(kwp_per_household * total)

    def bus_index(self, bus_ids: np.ndarray | list[int]) -> np.ndarray:
        """Row positions in :attr:`bus` of the given bus ids."""
        order = np.argsort(self.bus["id"])
        pos = np.searchsorted(self.bus["id"], np.asarray(bus_ids), sorter=order)
        return order[pos]

    # --- tree structure --------------------------------------------------------------------------------
    def tree(self) -> dict[int, tuple[int, int]]:
        """Parent of every non-slack bus: ``{bus_id: (parent_bus_id, line_row)}`` (breadth first)."""
        adjacency: dict[int, list[tuple[int, int]]] = {int(b): [] for b in self.bus["id"]}
        for k, ln in enumerate(self.line):
            adjacency[int(ln["from_bus"])].append((int(ln["to_bus"]), k))
            adjacency[int(ln["to_bus"])].append((int(ln["from_bus"]), k))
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

    def feeder_index(self) -> np.ndarray:
        """Which outgoing feeder (0, 1, ... in line order at the busbar) each injection bus hangs on."""
        parent = self.tree()
        heads = [int(ln[end]) for ln in self.line for end in ("from_bus", "to_bus")]
        heads = [b for b in dict.fromkeys(heads) if b in parent and parent[b][0] == self.slack_bus]
        head_no = {h: i for i, h in enumerate(heads)}
        out = np.empty(self.n_load_bus, dtype=np.int64)
        for j, b in enumerate(self.load_bus_ids.tolist()):
            while parent[b][0] != self.slack_bus:
                b = parent[b][0]
            out[j] = head_no[b]
        return out

    def path_length_km(self) -> np.ndarray:
        """Cable length from the busbar to each injection bus [km], shape (n_load_bus,)."""
        parent = self.tree()
        out = np.empty(self.n_load_bus)
        for j, b in enumerate(self.load_bus_ids.tolist()):
            total = 0.0
            while b != self.slack_bus:
                b, k = parent[b]
                total += float(self.line["length_km"][k])
            out[j] = total
        return out

    def with_length_scale(self, scale: float) -> Feeder:
        """Return a copy with every line's length, r, x and c multiplied by ``scale`` [-]."""
        line = self.line.copy()
        for name in ("length_km", "r_ohm", "x_ohm", "c_nf"):
            line[name] = line[name] * scale
        return Feeder(
            self.name, self.bus.copy(), line, self.slack_bus, self.v_slack_pu, self.f_hz, dict(self.meta)
        )
