"""The DP's loops compiled (numba, over the count band) and in numpy (dense) give the same results bit for
bit, and the controller uses the compiled ones where numba is installed (it is in the development and CI
environment)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from controller import dp_kernels as k
from tests.controller.test_routes_agree import problems


def _inputs(rng: np.random.Generator, n: int, g: int) -> k.BandCosts:
    """Random step-cost inputs of :func:`controller.dp_kernels.forward_band_loops`: costs of both signs,
    soft and hard groups, count bands that widen, narrow, leave ``0..n`` and are empty at some steps."""
    on_cost = rng.normal(0.5, 1.0, (g, n))
    extra0 = np.where(rng.random((g, n)) < 0.5, 0.0, rng.normal(0.0, 0.3, (g, n)))
    extra1 = rng.normal(0.0, 0.3, (g, n))
    soc0 = rng.uniform(0.0, 5.0, g)
    e = rng.uniform(0.2, 1.0, g)
    cum_draw = np.concatenate([np.zeros((g, 1)), np.cumsum(rng.uniform(0.0, 0.8, (g, n)), axis=1)], axis=1)
    soft = rng.random(g) < 0.5
    lo = np.sort(rng.integers(-1, n // 2 + 1, (g, n + 1)), axis=1).astype(np.int64)
    hi = (lo + rng.integers(-1, n // 2 + 2, (g, n + 1))).astype(np.int64)
    return k.BandCosts(on_cost, extra0, extra1, soc0, e, cum_draw, soft, 2.0, lo, hi)


@settings(max_examples=80, deadline=None)
@given(
    st.integers(1, 40),
    st.integers(1, 4),
    st.sampled_from([0.0, 0.01, 0.3]),
    st.integers(0, 2**32 - 1),
)
def test_compiled_band_and_numpy_dp_agree(n, g, csw, seed):
    """The compiled pass over the count band gives the dense numpy pass's values everywhere, its choices
    inside the band (all the backtrack reads), and the same plans."""
    assert k.COMPILED  # the environment the tests run in has numba: the compiled path is what runs
    rng = np.random.default_rng(seed)
    args = _inputs(rng, n, g)
    on_before = rng.random(g) < 0.5
    v_c, f_c = k.forward_band(*args, csw, on_before)
    v_n, f_n = k.forward_numpy(*k.step_costs_numpy(args), csw, on_before)
    assert np.array_equal(v_c, v_n)
    lo, hi = args.lo, args.hi
    c = np.arange(n + 1)
    band = (c[None, None] >= lo[:, 1:].T[:, :, None]) & (c[None, None] <= hi[:, 1:].T[:, :, None])
    assert np.array_equal(f_c[band], f_n[band])
    assert not f_c[~band].any()
    flat = v_n.reshape(g, -1)
    finite = np.isfinite(flat.min(axis=1))
    best = np.argmin(flat, axis=1)
    c_end, b_end = (best // 2).astype(np.int64), (best % 2).astype(np.int64)
    if finite.all():
        assert np.array_equal(k.backtrack(f_c, c_end, b_end), k.backtrack_numpy(f_n, c_end, b_end))


def test_the_band_pass_is_the_plain_loops_compiled():
    """The pure-Python loops (what runs without numba if called directly) equal their compiled form."""
    rng = np.random.default_rng(7)
    args = _inputs(rng, 12, 3)
    on_before = np.array([True, False, True])
    v_c, f_c = k.forward_band(*args, 0.1, on_before)
    v_p, f_p = k.forward_band_loops(*args, 0.1, on_before)
    assert np.array_equal(v_c, v_p) and np.array_equal(f_c, f_p)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 60), st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_compiled_and_numpy_propagation_agree(n1, g, seed):
    rng = np.random.default_rng(seed)
    lo = rng.integers(-1, n1 + 1, (g, n1)).astype(np.int64)
    hi = rng.integers(-1, n1 + 2, (g, n1)).astype(np.int64)
    lo_c, hi_c, lo_n, hi_n = lo.copy(), hi.copy(), lo.copy(), hi.copy()
    k.propagate(lo_c, hi_c)
    k.propagate_numpy(lo_n, hi_n)
    assert np.array_equal(lo_c, lo_n) and np.array_equal(hi_c, hi_n)
    # the closure holds: steps of 0 or 1 are possible between neighbours wherever the bounds allow
    assert np.all(lo_n[:, 1:] >= lo_n[:, :-1]) and np.all(hi_n[:, 1:] <= hi_n[:, :-1] + 1)


@settings(max_examples=40, deadline=None)
@given(problems())
def test_the_controller_without_numba_gives_the_same_plans(problem):
    """A controller installed without the ``fast`` extra runs the numpy loops: every route's answer is the
    same, here the fast route on random small problems."""
    import pytest

    from controller import dp, formulation
    from controller.problem import SolverOptions
    from controller.solve import solve

    opts = SolverOptions(route="fast", time_limit_s=20.0)
    compiled = solve(problem, opts)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(dp, "COMPILED", False)
        mp.setattr(dp, "backtrack", k.backtrack_numpy)
        mp.setattr(formulation, "propagate", k.propagate_numpy)
        plain = solve(problem, opts)
    assert plain.status == compiled.status
    assert plain.objective_eur == compiled.objective_eur
    if compiled.schedule is not None and plain.schedule is not None:
        assert np.array_equal(plain.schedule.ewh_on, compiled.schedule.ewh_on)
