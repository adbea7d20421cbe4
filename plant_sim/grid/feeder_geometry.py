"""Plan-view positions of the rooftops of a feeder, drawn from its topology (pure numpy).

A feeder description has no coordinates, only the tree and the line lengths. The rooftop sites that the
PV minute model needs (:mod:`plant_sim.inputs.pv_minute`) are laid out by this rule:

1. the busbar (slack) is at the origin;
2. the ``n`` outgoing feeders leave it in evenly spread directions, ``2 pi f / n`` for feeder
   ``f = 0 .. n - 1`` in line order (two feeders: opposite, east and west);
3. every line is straight and as long as its street distance ``feeder.line["length_km"]``;
4. at a bus, the first child (in line order) continues the direction of the line that feeds the bus;
   further children turn 90 degrees, alternating sides: the second to the left (counter-clockwise),
   the third to the right, the fourth to the left again, ...;
5. the ``n_h`` households of a bus are spread evenly along the line that feeds it, at the fractions
   ``(h + 0.5) / n_h`` of the way from the parent bus to the bus (``h = 0 .. n_h - 1``); a bus with no
   households gets one site at the bus itself.

So the distance between two buses is the straight-line distance of this street plan, at most their
cable distance.
"""

from __future__ import annotations

import numpy as np

from plant_sim.grid.feeder import Feeder


def bus_positions_m(feeder: Feeder) -> dict[int, np.ndarray]:
    """Plan position of every bus under the rule of the module docstring.

    Parameters
    ----------
    feeder : Feeder
        A validated radial feeder.

    Returns
    -------
    dict
        ``{bus_id: array([x_m, y_m])}`` for every bus, slack included [m].
    """
    parent = feeder.tree()
    children: dict[int, list[tuple[int, int]]] = {int(b): [] for b in feeder.bus["id"]}
    for b, (p, k) in parent.items():
        children[p].append((k, b))
    for kids in children.values():
        kids.sort()  # line order
    pos = {feeder.slack_bus: np.zeros(2)}
    direction: dict[int, float] = {}  # angle of the line that feeds each bus [rad]
    heads = children[feeder.slack_bus]
    for f, (_, b) in enumerate(heads):
        direction[b] = 2.0 * np.pi * f / len(heads)
    stack = [b for _, b in reversed(heads)]
    while stack:
        b = stack.pop()
        p, k = parent[b]
        length_m = float(feeder.line["length_km"][k]) * 1000.0
        pos[b] = pos[p] + length_m * np.array([np.cos(direction[b]), np.sin(direction[b])])
        for n, (_, c) in enumerate(children[b]):
            turn = 0.0 if n == 0 else (np.pi / 2.0 if n % 2 == 1 else -np.pi / 2.0)
            direction[c] = direction[b] + turn
        stack.extend(c for _, c in reversed(children[b]))
    return pos


def rooftop_positions_m(feeder: Feeder) -> list[np.ndarray]:
    """Rooftop (PV site) positions of every injection bus under the rule of the module docstring.

    Parameters
    ----------
    feeder : Feeder
        A validated radial feeder.

    Returns
    -------
    list of numpy.ndarray
        One array per injection bus in the order of :attr:`Feeder.load_bus_ids`, shape
        (max(households, 1), 2), columns x and y [m].
    """
    pos = bus_positions_m(feeder)
    parent = feeder.tree()
    out = []
    for b, n_h in zip(feeder.load_bus_ids.tolist(), feeder.households.tolist(), strict=True):
        if n_h <= 0:
            out.append(pos[b][None, :].copy())
            continue
        frac = (np.arange(n_h) + 0.5) / n_h
        start = pos[parent[b][0]]
        out.append(start[None, :] + frac[:, None] * (pos[b] - start)[None, :])
    return out
