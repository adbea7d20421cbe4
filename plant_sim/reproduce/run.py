"""Run the reproduction end to end: tasks through the engine and the cache, then ``results.json``, the
figures and ``report.md`` into one directory."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from plant_sim.reproduce.figures import draw_figures
from plant_sim.reproduce.report import write_report

if TYPE_CHECKING:
    from api.client import ClientFactory


def json_safe(obj: object) -> object:
    """``obj`` with numpy scalars as Python numbers and non-finite floats as ``None`` (JSON has neither)."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def floating_point_path() -> dict[str, Any]:
    """The floating-point path this process computes on (results.json's ``run.floating_point_path``).

    The closed loop's MILPs choose between equally good plans by the last bits of their inputs, so runs on
    paths that differ there differ in their numbers (docs/decisions.md #26). Keys: ``numpy_avx512``
    (whether numpy dispatches its loops to AVX-512 code), ``npy_disable_cpu_features`` and
    ``openblas_coretype`` (the environment variables that choose the path, ``None`` when unset).
    """
    from numpy._core._multiarray_umath import __cpu_features__

    return {
        "numpy_avx512": bool(__cpu_features__.get("X86_V4", False)),
        "npy_disable_cpu_features": os.environ.get("NPY_DISABLE_CPU_FEATURES"),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
    }


# -------------------------------------------------------------------------------------------- figures


def write_all(results: dict, out: Path) -> dict[str, Path]:
    """``results.json``, every figure and ``report.md`` into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    figures = draw_figures(results, out)
    (out / "results.json").write_text(json.dumps(json_safe(results), indent=2))
    report = write_report(results, out, figures)
    return {"results": out / "results.json", "report": report, **{p.stem: p for p in figures}}


def reproduce_to(out: Path, variant: str = "full", **kw: Any) -> dict[str, Path]:
    """Run the reproduction ``variant`` (:func:`run_pipeline`, same keyword arguments) and write
    ``results.json``, the figures and ``report.md`` into ``out``; returns their paths."""
    return write_all(run_pipeline(out, variant, **kw), out)


def run_pipeline(
    out: Path,
    variant: str = "full",
    *,
    engine: str = "dask",
    workers: int | None = None,
    scheduler_address: str | None = None,
    cache_dir: Path | None = None,
    settings=None,
    on_task=None,
    say=None,
    client_factory: ClientFactory,
) -> dict:
    """The results of :func:`plant_sim.reproduce.pipeline.reproduce` run on an engine through the cache
    (nothing is written but the cache).

    Parameters
    ----------
    out : output directory (the cache in ``out/cache``).
    variant : ``full``, ``quick`` or ``smoke``.
    engine, workers, scheduler_address : see :func:`plant_sim.reproduce.engine.make_engine`.
    cache_dir : the result cache (default ``out/cache``).
    settings : :class:`plant_sim.reproduce.pipeline.Settings`.
    on_task : ``on_task(task, result, cached)`` after every task (progress).
    say : ``say(message)`` at every round (progress).
    client_factory : opens the controller of every closed loop (:data:`api.client.ClientFactory`, a
        top-level function so that it pickles to worker processes; ``pvdr reproduce`` passes
        :func:`api.inprocess.direct_client`).
    """
    import functools
    import shutil
    import tempfile
    import time

    from plant_sim.inputs.feeder_year import YEAR_CACHE_ENV
    from plant_sim.reproduce.cache import CachedRunner, ResultCache
    from plant_sim.reproduce.engine import make_engine
    from plant_sim.reproduce.pipeline import reproduce
    from plant_sim.reproduce.runner import run_task
    from plant_sim.reproduce.scenarios import code_version

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    version = code_version()
    cache_path = Path(cache_dir) if cache_dir is not None else out / "cache"
    cache = ResultCache(cache_path, version)
    t0 = time.perf_counter()
    # the workers of a pool or a local Dask cluster load the year the main process builds
    # (plant_sim.inputs.feeder_year) from a folder of the result cache that lives as long as the run
    years = None
    if engine != "serial" and scheduler_address is None:
        cache_path.mkdir(parents=True, exist_ok=True)
        years = tempfile.mkdtemp(prefix="years-", dir=cache_path)
        os.environ[YEAR_CACHE_ENV] = years
    try:
        with make_engine(engine, workers, scheduler_address) as eng:
            fn = functools.partial(run_task, client_factory=client_factory)
            runner = CachedRunner(eng, cache, fn=fn, on_done=on_task)
            results = reproduce(variant, runner, settings, say)
            results["run"].update(
                engine=eng.name if scheduler_address is None else f"dask @ {scheduler_address}",
                workers=eng.n_workers,
                code_version=version,
                floating_point_path=floating_point_path(),
            )
    finally:
        if years is not None:
            os.environ.pop(YEAR_CACHE_ENV, None)
            shutil.rmtree(years, ignore_errors=True)
    results["run"]["wall_seconds"] = time.perf_counter() - t0
    return results
