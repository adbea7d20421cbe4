"""How close the controller's linear voltage model is to the plant's AC power flow in the minutes over the
rise limit (pure numpy).

The ``voltage`` controller mode plans with LinDistFlow sensitivities of the active injections at the safe
linearisation voltage (:mod:`controller.linear_voltage`). This module applies the same model to what the
plant did in each minute whose highest rise (AC power flow) exceeded the limit, and reports the error of
the predicted highest rise: where the model misses, the plan cannot see the violation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controller.linear_voltage import predict_rise_pu, safe_linearisation_pu, voltage_sensitivity
from plant_sim.grid.feeder import Feeder
from plant_sim.grid.network_model import network_from_feeder


def linear_rise_in_violations(
    p_inj_kw: np.ndarray, v_rise_max_pu: np.ndarray, feeder: Feeder, v_rise_limit_pu: float = 0.03
) -> dict[str, Any]:
    """The linear model's predicted highest rise against the AC power flow's in the minutes over the limit.

    Parameters
    ----------
    p_inj_kw : (T, n) net active injection per load bus, generator convention (PV - load - heaters), columns
        in the order of ``feeder.load_bus_ids`` [kW].
    v_rise_max_pu : (T,) highest rise over the busbar per minute from the AC power flow [p.u.].
    feeder : the plant's feeder.
    v_rise_limit_pu : rise limit [p.u.].

    Returns
    -------
    dict
        ``minutes`` over the limit; over those minutes, with ``error = predicted - actual`` [p.u.]:
        ``max_abs_error_pu``, ``p99_abs_error_pu``, ``mean_error_pu``, ``max_under_prediction_pu`` (the
        largest ``actual - predicted``, 0 if the model never under-predicts) and ``predicted_over_limit``
        (minutes the model also puts over the limit). The errors are ``None`` without such minutes.
    """
    rise = np.asarray(v_rise_max_pu, dtype=float)
    over = rise > v_rise_limit_pu
    out: dict[str, Any] = {"minutes": int(over.sum())}
    keys = ("max_abs_error_pu", "p99_abs_error_pu", "mean_error_pu", "max_under_prediction_pu")
    if not over.any():
        return out | dict.fromkeys(keys) | {"predicted_over_limit": 0}
    network = network_from_feeder(feeder)
    sens = voltage_sensitivity(network, v_lin_pu=safe_linearisation_pu(feeder.v_slack_pu, v_rise_limit_pu))
    cols = network.injection_columns([int(b) for b in feeder.load_bus_ids])
    p = np.zeros((int(over.sum()), network.injection_bus_ids.size))
    p[:, cols] = np.asarray(p_inj_kw, dtype=float)[over]
    predicted = predict_rise_pu(sens, p).max(axis=1)
    err = predicted - rise[over]
    return out | {
        "max_abs_error_pu": float(np.abs(err).max()),
        "p99_abs_error_pu": float(np.quantile(np.abs(err), 0.99)),
        "mean_error_pu": float(err.mean()),
        "max_under_prediction_pu": float(max(0.0, -err.min())),
        "predicted_over_limit": int((predicted > v_rise_limit_pu).sum()),
    }


def combine(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """Several blocks' checks as one: minutes summed, maxima over all, the mean weighted by minutes, the p99
    as the largest block p99 (an upper bound of the pooled one)."""
    with_minutes = [p for p in parts if p["minutes"] > 0]
    total = sum(int(p["minutes"]) for p in parts)
    if not with_minutes:
        return dict(parts[0]) | {"minutes": total}
    return {
        "minutes": total,
        "max_abs_error_pu": max(p["max_abs_error_pu"] for p in with_minutes),
        "p99_abs_error_pu": max(p["p99_abs_error_pu"] for p in with_minutes),
        "mean_error_pu": sum(p["mean_error_pu"] * p["minutes"] for p in with_minutes) / total,
        "max_under_prediction_pu": max(p["max_under_prediction_pu"] for p in with_minutes),
        "predicted_over_limit": sum(int(p["predicted_over_limit"]) for p in parts),
    }
