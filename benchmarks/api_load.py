"""API load benchmark (not a test): N feeders, one control request per simulated hour each, all at once.

Starts ``pvdr serve`` as a subprocess on a free loopback port with a fresh SQLite file, registers the
feeders, stores the day's prices, then for every hour of a simulated day sends each feeder's control
request concurrently (one asyncio client) and measures the latency of every answer. Prints
``requests``, ``errors`` (and ``error_kinds``), ``p50_ms``, ``p99_ms``, ``late`` (answers after the deadline),
``late_over_0_5_s``, ``fallbacks``, ``decision_sources``, ``fallback_reasons`` (``status: termination``
of each fallback answer), ``optimal_share``, ``worst_hour`` (the burst with the lowest optimal share, and
the highest per-burst p99) and ``healthz_p99_ms`` (``/healthz`` polled every 50 ms during the bursts by a
process of its own) (``--json``: one JSON object). Traffic goes to 127.0.0.1 only and the run
is bounded (feeders x hours requests).

Usage: ``python benchmarks/api_load.py --json [--feeders 50] [--hours 24] [--deadline-s 5] [--workers 2]``
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import json
import math
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import _service  # noqa: E402

DAY = dt.date(2026, 6, 21)
TZ = dt.timezone(dt.timedelta(hours=1))
#: Requests without an answer, by kind: the httpx exception's class or ``HTTP <status>``.
error_kinds: dict[str, int] = {}


def _profile(rng: np.random.Generator) -> list[float]:
    k = np.arange(144)
    base = 0.05 + 0.35 * np.exp(-(((k - 44) / 8.0) ** 2)) + 0.25 * np.exp(-(((k - 115) / 10.0) ** 2))
    return [round(float(x), 4) for x in base * rng.uniform(0.8, 1.2)]


def _feeder(i: int, rng: np.random.Generator) -> dict:
    return {
        "feeder_id": f"bench-{i:03d}",
        "timezone": "Europe/Zurich",
        "p_min_kw": -60.0,
        "p_max_kw": 220.0,
        "c_sw_eur": 0.01,
        "ewh_groups": [
            {
                "group_id": f"ewh-{g}",
                "p_rated_kw": 45.0,
                "soc_max_kwh": 100.0,
                "draw_profile_kwh": _profile(rng),
            }
            for g in range(2)
        ],
        "pv_groups": [
            {"group_id": "pv-ramp", "p_rated_kw": 90.0, "control": "ramp"},
            {"group_id": "pv-grouped", "p_rated_kw": 90.0, "control": "on_off"},
        ],
    }


def _pv(start: int, peak_kw: float) -> list[float]:
    k = np.arange(start, 144)
    x = np.clip(np.sin(math.pi * (k - 33) / 90.0), 0.0, None) * peak_kw
    x[(k < 33) | (k > 123)] = 0.0
    return [round(float(v), 3) for v in x]


def _request(hour: int, soc: list[float], peak_kw: float, deadline_s: float) -> dict:
    start = 6 * hour
    n = 144 - start
    return {
        "interval_start": dt.datetime(DAY.year, DAY.month, DAY.day, hour, tzinfo=TZ).isoformat(),
        "p_transformer_measured_kw": 10.0,
        "ewh_states": [{"group_id": f"ewh-{g}", "soc_kwh": soc[g]} for g in range(2)],
        "pv_forecasts": [
            {"group_id": "pv-ramp", "p_kw": _pv(start, peak_kw)},
            {"group_id": "pv-grouped", "p_kw": _pv(start, peak_kw)},
        ],
        "p_load_forecast_kw": [20.0] * n,
        "deadline_s": deadline_s,
    }


def _probe_health(base: str, stop, out) -> None:
    """GET /healthz every 50 ms on its own connection until ``stop`` is set; latencies [ms] to ``out``.

    Runs in its own process so the client's work on the burst does not delay the probe."""
    ms: list[float] = []
    with httpx.Client(base_url=base, timeout=30.0) as probe:
        while not stop.is_set():
            t0 = time.perf_counter()
            try:
                ok = probe.get("/healthz").status_code == 200
            except httpx.HTTPError:
                ok = False
            ms.append((time.perf_counter() - t0) * 1000.0 if ok else math.inf)
            stop.wait(0.05)
    out.put(ms)


async def _burst(
    http: httpx.AsyncClient, hour: int, soc: np.ndarray, peaks: np.ndarray, deadline_s: float
) -> list[tuple[float, dict | None]]:
    """Every feeder's control request of ``hour`` at once: (latency [s], answer or None) per feeder."""

    async def one(i: int) -> tuple[float, dict | None]:
        body = _request(hour, list(soc[i]), float(peaks[i]), deadline_s)
        t0 = time.perf_counter()
        try:
            r = await http.post(f"/v1/feeders/bench-{i:03d}/control-requests", json=body)
        except httpx.HTTPError as exc:
            error_kinds[type(exc).__name__] = error_kinds.get(type(exc).__name__, 0) + 1
            return time.perf_counter() - t0, None
        if r.status_code not in (200, 201):
            kind = f"HTTP {r.status_code}"
            error_kinds[kind] = error_kinds.get(kind, 0) + 1
            return time.perf_counter() - t0, None
        return time.perf_counter() - t0, r.json()

    return await asyncio.gather(*(one(i) for i in range(len(peaks))))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--feeders", type=int, default=50)
    ap.add_argument("--hours", type=int, default=24, help="hours of the day, one burst each, from 00:00")
    ap.add_argument("--deadline-s", type=float, default=5.0, help="deadline of every control request [s]")
    ap.add_argument("--executor", choices=["process", "thread"], default="process")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="pvdr-bench-"))
    service = _service.start(tmp, ["--solver-executor", args.executor, "--solver-workers", str(args.workers)])
    base, token = service.base_url, service.token
    headers = {"Authorization": f"Bearer {token}"}
    latencies: list[float] = []
    errors = fallbacks = requests = 0
    sources: dict[str, int] = {}
    reasons: dict[str, int] = {}  # "status: termination" of the fallback answers
    health_ms: list[float] = []
    restarts = None
    hours = min(args.hours, 24)
    worst_hour: dict[str, float] = {"optimal_share": 1.0, "p99_ms": 0.0}
    try:
        with httpx.Client(base_url=base, headers=headers, timeout=60.0) as http:
            _service.wait_healthy(service)
            time.sleep(2.0)  # let the spawned solver workers import their stack
            rng = np.random.default_rng(7)
            peaks = rng.uniform(120.0, 170.0, args.feeders)
            soc = rng.uniform(20.0, 60.0, (args.feeders, 2))
            prices = [round(40 + 25 * math.sin(2 * math.pi * (h - 5) / 24), 2) for h in range(24)]
            for i in range(args.feeders):
                fid = f"bench-{i:03d}"
                http.post("/v1/feeders", json=_feeder(i, rng)).raise_for_status()
                http.put(f"/v1/feeders/{fid}/prices/{DAY.isoformat()}", json={"price_eur_per_mwh": prices})
        ctx = multiprocessing.get_context("spawn")
        stop, queue = ctx.Event(), ctx.Queue()
        prober = ctx.Process(target=_probe_health, args=(base, stop, queue), daemon=True)
        prober.start()

        async def day() -> None:
            nonlocal errors, fallbacks, requests
            limits = httpx.Limits(
                max_connections=args.feeders + 10, max_keepalive_connections=args.feeders + 10
            )
            timeout = httpx.Timeout(max(60.0, 4 * args.deadline_s), pool=None)
            async with httpx.AsyncClient(
                base_url=base, headers=headers, timeout=timeout, limits=limits
            ) as http:
                for hour in range(hours):
                    answers = await _burst(http, hour, soc, peaks, args.deadline_s)
                    n_optimal = 0
                    lat_hour = []
                    for i, (elapsed, ans) in enumerate(answers):
                        requests += 1
                        latencies.append(elapsed * 1000.0)
                        lat_hour.append(elapsed * 1000.0)
                        if ans is None:
                            errors += 1
                            continue
                        d = ans["diagnostics"]
                        sources[d["decision_source"]] = sources.get(d["decision_source"], 0) + 1
                        n_optimal += d["decision_source"] == "optimal"
                        fallbacks += int(d["fallback_used"])
                        if d["fallback_used"]:
                            key = f"{d['status']}: {d['termination']}"
                            reasons[key] = reasons.get(key, 0) + 1
                        # the plant follows the plan: SoC at the end of the commanded hour
                        for g, e in enumerate(ans["plan"]["ewh"]):
                            soc[i, g] = min(e["soc_kwh"][min(6, len(e["soc_kwh"]) - 1)], 100.0)
                    share = n_optimal / max(len(answers), 1)
                    if share < worst_hour["optimal_share"]:
                        worst_hour.update(hour=hour, optimal_share=round(share, 4))
                    worst_hour["p99_ms"] = max(
                        worst_hour["p99_ms"], round(float(np.percentile(lat_hour, 99)), 1)
                    )

        asyncio.run(day())
        ready = httpx.get(f"{base}/readyz", headers=headers, timeout=30.0).json()
        restarts = ready.get("solver_pool_restarts")
        stop.set()
        health_ms = queue.get(timeout=60.0)
        prober.join(30.0)
    finally:
        _service.stop(service)
    health = np.asarray(health_ms) if health_ms else np.full(1, np.nan)
    lat = np.asarray(latencies) if latencies else np.zeros(1)
    out = {
        "requests": requests,
        "errors": errors,
        "error_kinds": dict(error_kinds),
        "p50_ms": round(float(np.percentile(lat, 50)), 1),
        "p99_ms": round(float(np.percentile(lat, 99)), 1),
        "max_ms": round(float(lat.max()), 1),
        # answers that came after the deadline, and after the deadline + 0.5 s
        "late": int(np.sum(lat > args.deadline_s * 1000.0)),
        "late_over_0_5_s": int(np.sum(lat > args.deadline_s * 1000.0 + 500.0)),
        "fallbacks": fallbacks,
        "decision_sources": sources,
        "fallback_reasons": reasons,
        "optimal_share": round(sources.get("optimal", 0) / max(requests, 1), 4),
        "worst_hour": worst_hour,
        # /healthz latency while the bursts ran (inf = a non-200 answer)
        "healthz_p99_ms": round(float(np.percentile(health, 99)), 1),
        "healthz_probes": int(health.size),
        "feeders": args.feeders,
        "hours": hours,
        "deadline_s": args.deadline_s,
        "executor": f"{args.executor} x{args.workers}",
        "solver_pool_restarts": restarts,
        "cpu_count": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>16}: {v}")
    return 0 if errors == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
