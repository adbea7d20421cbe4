"""Random problems without grid rows and a digest of their bulk models, for the golden test that the grid
rows leave the model of eq. (1)-(7) bit for bit as it was (``data/models_without_rows.json``).

Uses only the types that exist without grid rows, so the digests can be recomputed by any version of the
controller: ``python -m tests.controller.baseline_models > tests/controller/data/models_without_rows.json``.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from controller.formulation import binding_steps, prepare
from controller.milp_model import build
from controller.problem import ControlProblem, EwhGroup, PvControl, PvGroup
from controller.rounding_cuts import rounding_cuts

N_PROBLEMS = 40


def problem(seed: int) -> ControlProblem:
    """A small random problem (1-h steps, 2-8 steps, 1-3 EWH groups, 0-3 PV groups)."""
    rng = np.random.default_rng(seed)
    n, g, s = int(rng.integers(2, 9)), int(rng.integers(1, 4)), int(rng.integers(0, 4))
    ewh = []
    for _ in range(g):
        cap = float(rng.uniform(1, 8))
        ewh.append(
            EwhGroup(
                float(rng.choice([1.0, 2.0])), float(rng.uniform(0, cap)), cap,
                rng.uniform(0, 1.0, n) * (rng.random(n) < 0.6), float(rng.uniform(0, 1.5)),
                bool(rng.integers(2)),
            )
        )  # fmt: skip
    ctl = PvControl.ON_OFF if rng.random() < 0.5 else PvControl.RAMP
    pv = []
    for _ in range(s):
        f = rng.uniform(0, 6, n) * (rng.random(n) < 0.7)
        pv.append(PvGroup(float(f.max()), f, ctl))
    return ControlProblem(
        24 - n, rng.uniform(-20, 120, n), rng.uniform(0, 8, n), tuple(ewh), tuple(pv),
        float(rng.uniform(-8, -1)), float(rng.uniform(4, 12)), c_sw_eur=float(rng.choice([0.0, 0.05])),
        dt_min=60.0, ignore_grid=bool(rng.random() < 0.1),
    )  # fmt: skip


def digests(p: ControlProblem) -> list[str]:
    """SHA-256 of every array of the plain, the screened compact (with cuts) and the state-graph model."""
    pp = prepare(p)
    can_max, can_min = binding_steps(pp)
    cuts = rounding_cuts(pp, can_max, can_min)
    models = [
        build(pp),
        build(pp, rounded=True, rows_max=can_max, rows_min=can_min, aggregate_ramp=True, cuts=cuts),
        build(pp, flow=True, rows_max=can_max, rows_min=can_min, aggregate_ramp=True),
    ]
    out = []
    for m in models:
        lp = m.lp
        h = hashlib.sha256()
        for arr in (lp.cost, lp.col_lower, lp.col_upper, lp.a.indptr, lp.a.indices, lp.a.data,
                    lp.row_lower, lp.row_upper, lp.integer):  # fmt: skip
            a = np.ascontiguousarray(arr)
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(a.tobytes())
        out.append(h.hexdigest())
    return out


if __name__ == "__main__":
    print(json.dumps({str(seed): digests(problem(seed)) for seed in range(N_PROBLEMS)}, indent=1))
