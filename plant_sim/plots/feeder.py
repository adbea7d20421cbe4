"""Topology plot of a radial feeder (matplotlib, Agg canvas, no pyplot state).

Schematic layout: the busbar is a vertical bar at x = 0, every bus sits at its cable distance from the busbar
along x [m], each outgoing feeder and each side branch gets its own horizontal lane. The trunk (the deepest
path) of every feeder stays on one lane. Lines are coloured by cable type and labelled with type and length.
"""

from __future__ import annotations

import io
from pathlib import Path

from plant_sim.grid.feeder import Feeder

_COLOURS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:gray",
)


def _layout(feeder: Feeder) -> tuple[dict[int, float], dict[int, float], dict[int, list[int]]]:
    """x [m] and lane y of every bus, and the children lists."""
    parent = feeder.tree()
    children: dict[int, list[int]] = {int(b): [] for b in feeder.bus["id"]}
    for b, (p, _) in parent.items():
        children[p].append(b)
    x: dict[int, float] = {feeder.slack_bus: 0.0}
    order = [feeder.slack_bus]
    for b in order:
        for c in children[b]:
            x[c] = x[b] + 1e3 * float(feeder.line["length_km"][parent[c][1]])
            order.append(c)
    depth: dict[int, float] = {}
    for b in reversed(order):
        depth[b] = max((depth[c] + x[c] - x[b] for c in children[b]), default=0.0)
    for b in children:
        children[b].sort(key=lambda c: -(depth[c] + x[c]))
    y: dict[int, float] = {}
    lane = [0.0]

    def place(b: int, y_b: float) -> None:
        y[b] = y_b
        for k, c in enumerate(children[b]):
            if k > 0:
                lane[0] += 1.0
            place(c, y_b if k == 0 else lane[0])

    for k, head in enumerate(children[feeder.slack_bus]):
        if k > 0:
            lane[0] += 1.6
        place(head, lane[0])
    y[feeder.slack_bus] = 0.0
    return x, y, children


def plot_feeder(feeder: Feeder, path: str | Path | None = None, *, dpi: int = 150) -> bytes:
    """Draw the feeder topology and return it as PNG bytes (also written to ``path`` if given).

    Parameters
    ----------
    feeder : Feeder
        The feeder to draw.
    path : str or pathlib.Path, optional
        Where to write the PNG (parent directories are created).
    dpi : int
        Resolution [dots per inch].

    Returns
    -------
    bytes
        The PNG image.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    x, y, children = _layout(feeder)
    parent = feeder.tree()
    n_lanes = max(y.values()) + 1
    fig = Figure(figsize=(11.0, 1.6 + 0.55 * n_lanes))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    types = sorted(set(feeder.line["cable_type"].tolist()) - {""})
    colour = {t: _COLOURS[k % len(_COLOURS)] for k, t in enumerate(types)}
    colour[""] = "black"
    heads = children[feeder.slack_bus]
    ax.plot([0, 0], [min(y[h] for h in heads) - 0.4, max(y[h] for h in heads) + 0.4], color="black", lw=6)
    ax.text(0, min(y[h] for h in heads) - 0.5, f"busbar {feeder.v_slack_pu:.2f} p.u.", ha="left", fontsize=8)
    for b, (p, k) in parent.items():
        ln = feeder.line[k]
        c = colour[str(ln["cable_type"])]
        ax.plot([x[p], x[p], x[b]], [y[p] if p != feeder.slack_bus else y[b], y[b], y[b]], color=c, lw=2.2)
        label = str(ln["cable_type"]).replace("NAYY ", "").replace(" SE", "") or "r/x"
        ax.text(
            (x[p] + x[b]) / 2,
            y[b] - 0.06,
            f"{label}\n{1e3 * ln['length_km']:.0f} m",
            ha="center",
            va="bottom",
            fontsize=6.5,
        )
    load = feeder.load_mask
    for b, hh, ewh in zip(
        feeder.bus["id"][load], feeder.bus["households"][load], feeder.bus["has_ewh"][load], strict=True
    ):
        b = int(b)
        ax.plot(x[b], y[b], "o", ms=13, mfc="white", mec="black", zorder=3)
        ax.text(x[b], y[b], str(b), ha="center", va="center", fontsize=7, zorder=4)
        ax.text(x[b], y[b] + 0.2, f"{hh} hh{' +EWH' if ewh else ''}", ha="center", va="top", fontsize=5.5)
    handles = [Line2D([0], [0], color=colour[t], lw=2.2, label=t) for t in types]
    ax.legend(handles=handles, loc="lower right", fontsize=7, frameon=False)
    ax.set_xlabel("cable distance from the busbar [m]")
    ax.set_yticks([])
    ax.set_ylim(n_lanes - 0.3, -1.0)
    for side in ("left", "right", "top"):
        ax.spines[side].set_visible(False)
    ax.set_title(
        f"{feeder.name}: {feeder.n_load_bus} buses, {int(feeder.households.sum())} households", fontsize=10
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    png = buf.getvalue()
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(png)
    return png
