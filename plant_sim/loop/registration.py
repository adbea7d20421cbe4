"""What the plant registers for the controller's feeder-aware modes: its network, where each group sits and
the limits of every outgoing feeder head.

The controller's modes (``transformer``, the paper's; ``feeder_heads``; ``voltage``) are described in
docs/controller.md. In mode ``transformer`` the plant registers no network (the registration a DSO without
a network model would send). Group members are injection-bus columns of the feeder
(:attr:`~plant_sim.grid.feeder.Feeder.load_bus_ids`); a member's share of its group is its share of the
group's rated power.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from api.client import BusConfig, FeederHeadConfig, GroupAtBus, LineConfig, NetworkConfig
from plant_sim.grid.feeder import Feeder
from plant_sim.grid.network_model import network_from_feeder

#: The controller modes the plant can register (docs/controller.md, "Controller modes").
CONTROLLER_MODES = ("transformer", "feeder_heads", "voltage")


def network_config(feeder: Feeder, p_load_mean_kw: np.ndarray) -> NetworkConfig:
    """``feeder`` as the service's network: every bus with its share of the passive load, every line.

    Parameters
    ----------
    p_load_mean_kw : mean passive load per injection bus (column order of ``feeder.load_bus_ids``), shape
        (n_load_bus,) [kW]; all zero spreads the load evenly.
    """
    load = np.asarray(p_load_mean_kw, dtype=float)
    share = load / load.sum() if load.sum() > 0 else np.zeros_like(load)
    by_bus = {int(b): float(x) for b, x in zip(feeder.load_bus_ids, share, strict=True)}
    line = feeder.line
    return NetworkConfig(
        slack_bus=int(feeder.slack_bus),
        v_nom_v=float(feeder.u_rated_v),
        v_source_pu=float(feeder.v_slack_pu),
        buses=[BusConfig(bus_id=int(b), load_share=by_bus.get(int(b), 0.0)) for b in feeder.bus["id"]],
        lines=[
            LineConfig(from_bus=int(a), to_bus=int(b), r_ohm=float(r), x_ohm=float(x))
            for a, b, r, x in zip(line["from_bus"], line["to_bus"], line["r_ohm"], line["x_ohm"], strict=True)
        ],
    )


def group_buses(feeder: Feeder, members: np.ndarray, p_kw_per_bus: np.ndarray) -> list[GroupAtBus]:
    """Where a group's members sit: one entry per member bus with its share of the group's power.

    Parameters
    ----------
    members : injection-bus columns of the group's members, shape (m,).
    p_kw_per_bus : rated power (heaters) or kWp (PV) per injection bus, shape (n_load_bus,) [kW].
    """
    m = np.asarray(members, dtype=np.int64)
    p = np.asarray(p_kw_per_bus, dtype=float)[m]
    share = p / p.sum() if p.sum() > 0 else np.full(m.size, 1.0 / max(m.size, 1))
    return [
        GroupAtBus(bus_id=int(feeder.load_bus_ids[j]), share=float(x)) for j, x in zip(m, share, strict=True)
    ]


def head_buses(feeder: Feeder) -> list[int]:
    """First bus of each outgoing feeder, in the controller's feeder order."""
    return [int(b) for b in network_from_feeder(feeder).head_bus_ids]


def feeder_head_limits(
    feeder: Feeder, p_min_kw: Mapping[int, float] | Sequence[float], p_max_kw: float
) -> list[FeederHeadConfig]:
    """Limits per outgoing feeder head: ``p_min_kw`` by head bus (or in feeder order), ``p_max_kw`` each."""
    heads = head_buses(feeder)
    if not isinstance(p_min_kw, Mapping) and len(p_min_kw) != len(heads):
        raise ValueError(
            f"feeder head limits: {len(p_min_kw)} p_min_kw given, the feeder has {len(heads)} outgoing "
            f"feeders (head buses {heads})"
        )
    lows = p_min_kw if isinstance(p_min_kw, Mapping) else dict(zip(heads, p_min_kw, strict=True))
    missing = [h for h in heads if h not in lows]
    if missing:
        raise ValueError(f"feeder head limits: no p_min_kw for head bus(es) {missing}")
    return [FeederHeadConfig(head_bus=h, p_min_kw=float(lows[h]), p_max_kw=float(p_max_kw)) for h in heads]
