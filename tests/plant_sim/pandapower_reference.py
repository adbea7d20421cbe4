"""pandapower's Newton-Raphson as the independent reference of pvdr's power flow on an imported net."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pandapower as pp


def ideal_busbar(net: Any) -> Any:
    """A copy of ``net`` with its MV/LV transformer replaced by the ideal busbar of the feeder import:
    transformers out of service, the ``ext_grid`` at the transformer's LV bus."""
    ref = copy.deepcopy(net)
    lv = int(ref.trafo.lv_bus.iloc[0])
    ref.trafo.loc[:, "in_service"] = False
    ref.ext_grid.loc[ref.ext_grid.index[0], "bus"] = lv
    return ref


def solve(ref: Any, bus_ids: np.ndarray) -> tuple[np.ndarray, float]:
    """Newton-Raphson from a flat start to 1e-10 MVA: the voltages of ``bus_ids`` [p.u.] and the
    ``ext_grid``'s active power [kW]."""
    pp.runpp(ref, algorithm="nr", tolerance_mva=1e-10, init="flat", numba=False, lightsim2grid=False)
    return ref.res_bus.loc[bus_ids, "vm_pu"].to_numpy(), float(ref.res_ext_grid["p_mw"].iloc[0]) * 1e3
