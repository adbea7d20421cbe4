"""A feeder's network and the buses of its groups, checked and turned into the controller's description.

:func:`check_feeder_network` collects every problem of a feeder configuration's network section (the
network itself, the groups' buses, the feeder heads, the mode's requirements) as JSON pointers into the
configuration and raises them once as :class:`api.problems.InvalidInput`; :func:`radial_network` builds
:class:`controller.network.RadialNetwork` from a checked configuration. Pure functions.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from api import schemas as s
from api.problems import InvalidInput, pointer
from controller.errors import ValidationIssue
from controller.network import NO_FEEDER, RadialNetwork, validate_network

#: Tolerance on shares that must sum to 1 [-].
SHARE_TOL = 1e-6

_PATH = re.compile(r"^(buses|lines)\[(\d+)\](?:\.(\w+))?$")


def _network_args(net: s.NetworkConfig) -> dict[str, object]:
    return {
        "bus_ids": [b.bus_id for b in net.buses],
        "line_from": [ln.from_bus for ln in net.lines],
        "line_to": [ln.to_bus for ln in net.lines],
        "line_r_ohm": [ln.r_ohm for ln in net.lines],
        "line_x_ohm": [ln.x_ohm for ln in net.lines],
        "slack_bus": net.slack_bus,
        "v_nom_v": net.v_nom_v,
        "transformer_r_ohm": net.transformer_r_ohm,
        "transformer_x_ohm": net.transformer_x_ohm,
    }


def _issue_pointer(issue: ValidationIssue) -> str:
    """The JSON pointer into the feeder configuration of a :func:`validate_network` issue."""
    m = _PATH.match(issue.field)
    if m is None:
        return pointer(["network", issue.field])
    table, row, column = m.group(1), int(m.group(2)), m.group(3)
    if table == "buses":
        return pointer(["network", "buses", row, "bus_id"])
    loc: list[str | int] = ["network", "lines", row]
    return pointer(loc + ([column] if column else []))


def radial_network(net: s.NetworkConfig) -> RadialNetwork:
    """The controller's network description of a checked configuration."""
    args = _network_args(net)
    return RadialNetwork(
        bus_ids=np.asarray(args["bus_ids"], dtype=np.int64),
        line_from=np.asarray(args["line_from"], dtype=np.int64),
        line_to=np.asarray(args["line_to"], dtype=np.int64),
        line_r_ohm=np.asarray(args["line_r_ohm"], dtype=float),
        line_x_ohm=np.asarray(args["line_x_ohm"], dtype=float),
        slack_bus=net.slack_bus,
        v_nom_v=net.v_nom_v,
        transformer_r_ohm=net.transformer_r_ohm,
        transformer_x_ohm=net.transformer_x_ohm,
    )


def _group_issues(
    kind: str, groups: Sequence[s.EwhGroupConfig | s.PvGroupConfig], known: set[int], slack: int, need: bool
) -> list[tuple[str, str]]:
    issues: list[tuple[str, str]] = []
    for i, g in enumerate(groups):
        if not g.buses:
            if need:
                issues.append((pointer([kind, i, "buses"]), "required in the feeder-aware controller modes"))
            continue
        for j, at in enumerate(g.buses):
            if at.bus_id == slack:
                issues.append((pointer([kind, i, "buses", j, "bus_id"]), "the slack bus carries no group"))
            elif at.bus_id not in known:
                issues.append(
                    (pointer([kind, i, "buses", j, "bus_id"]), f"{at.bus_id} is not a bus of network")
                )
        total = sum(at.share for at in g.buses)
        if abs(total - 1.0) > SHARE_TOL:
            issues.append((pointer([kind, i, "buses"]), f"shares must sum to 1, got {total:.6g}"))
        seen = [at.bus_id for at in g.buses]
        if len(set(seen)) != len(seen):
            issues.append((pointer([kind, i, "buses"]), "a bus is listed twice"))
    return issues


def _head_issues(cfg: s.FeederConfig, network: RadialNetwork | None) -> list[tuple[str, str]]:
    issues: list[tuple[str, str]] = []
    for i, head in enumerate(cfg.feeder_heads):
        if head.p_min_kw >= head.p_max_kw:
            issues.append(
                (
                    pointer(["feeder_heads", i, "p_max_kw"]),
                    f"p_min_kw ({head.p_min_kw:g}) must be < p_max_kw ({head.p_max_kw:g})",
                )
            )
    if network is None:
        if cfg.feeder_heads:
            issues.append((pointer(["network"]), "feeder_heads need the network"))
        return issues
    heads = set(network.head_bus_ids.tolist())
    listed: dict[int, int] = {}
    for i, head in enumerate(cfg.feeder_heads):
        if head.head_bus not in heads:
            issues.append(
                (
                    pointer(["feeder_heads", i, "head_bus"]),
                    f"{head.head_bus} is not the first bus of a feeder",
                )
            )
        elif head.head_bus in listed:
            issues.append(
                (pointer(["feeder_heads", i, "head_bus"]), f"repeats feeder_heads/{listed[head.head_bus]}")
            )
        else:
            listed[head.head_bus] = i
    if cfg.controller_mode == "feeder_heads":
        missing = sorted(heads - set(listed))
        if missing:
            issues.append(
                (pointer(["feeder_heads"]), f"no limits for the feeders starting at buses {missing}")
            )
    return issues


def check_feeder_network(cfg: s.FeederConfig) -> None:
    """Raise :class:`api.problems.InvalidInput` listing every problem of the network section of ``cfg``."""
    issues: list[tuple[str, str]] = []
    feeder_aware = cfg.controller_mode != "transformer"
    network: RadialNetwork | None = None
    if cfg.network is None:
        if feeder_aware:
            issues.append((pointer(["network"]), f"required in controller mode {cfg.controller_mode!r}"))
    else:
        found = validate_network(**_network_args(cfg.network))  # type: ignore[arg-type]
        issues.extend((_issue_pointer(i), i.problem) for i in found)
        if not found:
            network = radial_network(cfg.network)
        shares = [b.load_share for b in cfg.network.buses]
        if any(shares) and abs(sum(shares) - 1.0) > SHARE_TOL:
            issues.append(
                (pointer(["network", "buses"]), f"load shares must sum to 1, got {sum(shares):.6g}")
            )
    if cfg.network is not None:
        known = {b.bus_id for b in cfg.network.buses}
        slack = cfg.network.slack_bus
        issues += _group_issues("ewh_groups", cfg.ewh_groups, known, slack, feeder_aware)
        issues += _group_issues("pv_groups", cfg.pv_groups, known, slack, feeder_aware)
    if cfg.v_margin_pu >= cfg.v_rise_limit_pu:
        issues.append(
            (
                pointer(["v_margin_pu"]),
                f"must be < v_rise_limit_pu ({cfg.v_rise_limit_pu:g}), got {cfg.v_margin_pu:g}",
            )
        )
    issues += _head_issues(cfg, network)
    if issues:
        raise InvalidInput("the feeder's network section is invalid", issues)


def group_feeder(network: RadialNetwork, at: list[s.GroupAtBus]) -> np.ndarray:
    """Share of a group's rated power on each outgoing feeder, shape (n_feeder,) [-]."""
    out = np.zeros(network.n_feeder)
    for a in at:
        f = int(network.feeder_of_bus[list(network.bus_ids).index(a.bus_id)])
        if f != NO_FEEDER:
            out[f] += a.share
    return out
