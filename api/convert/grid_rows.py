"""A feeder's controller mode as the controller's grid limit rows (:class:`controller.problem.GridLimitRow`).

- ``transformer``: no rows (eq. (1) at the transformer only, the paper's controller).
- ``feeder_heads``: one row per outgoing feeder in kW: the power into the feeder,
  ``load share x p_load + sum_g share_g P_g B_g - sum_s share_s (P_pv_s - P_shed_s)``, held within the
  feeder's ``p_min_kw .. p_max_kw``; soft like the transformer rows.
- ``voltage``: one row per bus but the slack, in p.u.: the LinDistFlow rise of
  :mod:`controller.linear_voltage`
  linearised at :func:`controller.linear_voltage.safe_linearisation_pu`, held below
  ``v_rise_limit_pu - v_margin_pu``. A heater's power lowers the rise (coefficient ``-R``), delivered PV
  raises it (``+R``); the passive load, spread over the buses by their ``load_share``, is the constant.
  Reactive power is not modelled (PV at unity power factor, loads as active power). The rows are soft: a
  violation of 1 p.u. at a node costs what the transformer rows charge for the kW that cause it there.

Pure functions over a checked configuration (:func:`api.convert.network.check_feeder_network`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from api import schemas as s
from api.convert.network import radial_network
from controller.linear_voltage import safe_linearisation_pu, voltage_sensitivity
from controller.network import RadialNetwork
from controller.problem import PENALTY_GRID_EUR_PER_KWH, GridLimitRow


def load_shares(cfg: s.NetworkConfig, network: RadialNetwork) -> np.ndarray:
    """Share of the passive load at each injection bus, shape (n_inj,) [-], summing to 1."""
    given = {b.bus_id: b.load_share for b in cfg.buses}
    shares = np.array([given.get(int(b), 0.0) for b in network.injection_bus_ids])
    return shares / shares.sum() if shares.sum() > 0 else np.full(shares.size, 1.0 / shares.size)


def group_matrix(network: RadialNetwork, groups: Sequence[s.EwhGroupConfig | s.PvGroupConfig]) -> np.ndarray:
    """Share of each group's rated power at each injection bus, shape (n_groups, n_inj) [-]."""
    col = {int(b): j for j, b in enumerate(network.injection_bus_ids)}
    out = np.zeros((len(groups), network.injection_bus_ids.size))
    for i, g in enumerate(groups):
        for at in g.buses:
            out[i, col[at.bus_id]] += at.share
    return out


def grid_rows(cfg: s.FeederConfig, p_load_kw: np.ndarray) -> tuple[GridLimitRow, ...]:
    """The rows of ``cfg.controller_mode`` for a horizon with passive load ``p_load_kw``, shape (N,) [kW]."""
    if cfg.controller_mode == "transformer" or cfg.network is None:
        return ()
    network = radial_network(cfg.network)
    load = load_shares(cfg.network, network)  # (n_inj,)
    ewh = group_matrix(network, cfg.ewh_groups)  # (G, n_inj)
    pv = group_matrix(network, cfg.pv_groups)  # (S, n_inj)
    p_load = np.asarray(p_load_kw, dtype=float)
    if cfg.controller_mode == "feeder_heads":
        return _head_rows(cfg, network, load, ewh, pv, p_load)
    return _voltage_rows(cfg, cfg.network, network, load, ewh, pv, p_load)


def _head_rows(
    cfg: s.FeederConfig,
    network: RadialNetwork,
    load: np.ndarray,
    ewh: np.ndarray,
    pv: np.ndarray,
    p_load: np.ndarray,
) -> tuple[GridLimitRow, ...]:
    feeder = np.asarray(network.feeder_of_bus)[np.isin(network.bus_ids, network.injection_bus_ids)]
    limits = {h.head_bus: h for h in cfg.feeder_heads}
    rows = []
    for f, head in enumerate(network.head_bus_ids.tolist()):
        on_f = (feeder == f).astype(float)
        lim = limits[head]
        rows.append(
            GridLimitRow(
                name=f"feeder head {head}",
                constant=p_load * float(load @ on_f),
                coef_ewh_per_kw=ewh @ on_f,
                coef_pv_per_kw=-(pv @ on_f),
                lower=lim.p_min_kw,
                upper=lim.p_max_kw,
            )
        )
    return tuple(rows)


def _voltage_rows(
    cfg: s.FeederConfig,
    net_cfg: s.NetworkConfig,
    network: RadialNetwork,
    load: np.ndarray,
    ewh: np.ndarray,
    pv: np.ndarray,
    p_load: np.ndarray,
) -> tuple[GridLimitRow, ...]:
    v_lin = safe_linearisation_pu(net_cfg.v_source_pu, cfg.v_rise_limit_pu)
    sens = voltage_sensitivity(network, v_lin_pu=v_lin)  # nodes = injection buses
    r = sens.r_pu_per_kw  # (n_nodes, n_inj) [p.u./kW], injections generator-positive
    constant = -np.outer(p_load, r @ load)  # (N, n_nodes): the passive load's (negative) rise
    coef_ewh = -(r @ ewh.T)  # (n_nodes, G): heaters consume
    coef_pv = r @ pv.T  # (n_nodes, S): delivered PV injects
    upper = cfg.v_rise_limit_pu - cfg.v_margin_pu
    # a violation of 1 p.u. at a node costs what the kW that cause it there cost at the transformer
    self_pu_per_kw = np.diag(r[:, network.injection_columns(sens.node_ids)])
    return tuple(
        GridLimitRow(
            name=f"bus {int(node)} voltage",
            constant=constant[:, n].copy(),
            coef_ewh_per_kw=coef_ewh[n].copy(),
            coef_pv_per_kw=coef_pv[n].copy(),
            upper=upper,
            penalty_eur_per_unit_h=PENALTY_GRID_EUR_PER_KWH / float(self_pu_per_kw[n]),
        )
        for n, node in enumerate(sens.node_ids)
    )
