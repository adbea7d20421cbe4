"""On-disk cache of task results, keyed by a hash of the task and the code version.

One JSON file per task, ``<dir>/<key[:2]>/<key>.json``, holding the task, the code version and the
result. Files are written atomically (temporary file + rename), so an interrupted reproduction leaves only
complete entries and the next run executes only what is missing. A changed task or changed code gives a
new key; stale entries are simply never read again (delete the directory to reclaim the space).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from plant_sim.reproduce.scenarios import Task, task_key


class ResultCache:
    """Task results on disk.

    Parameters
    ----------
    directory : where the entries live (created on demand).
    version : code version the keys are bound to (:func:`plant_sim.reproduce.scenarios.code_version`).
    """

    def __init__(self, directory: str | Path, version: str):
        self.directory = Path(directory)
        self.version = version

    def key(self, task: Task) -> str:
        return task_key(task, self.version)

    def path(self, task: Task) -> Path:
        k = self.key(task)
        return self.directory / k[:2] / f"{k}.json"

    def get(self, task: Task) -> dict[str, Any] | None:
        """The stored result of ``task``, or ``None`` (missing or unreadable entries count as missing)."""
        p = self.path(task)
        try:
            entry = json.loads(p.read_text())
        except (OSError, ValueError):
            return None
        if entry.get("code") != self.version or entry.get("task") != task.to_dict():
            return None
        return entry["result"]

    def put(self, task: Task, result: dict[str, Any]) -> Path:
        """Store ``result`` for ``task`` atomically; returns the entry's path."""
        p = self.path(task)
        p.parent.mkdir(parents=True, exist_ok=True)
        blob = json.dumps({"task": task.to_dict(), "code": self.version, "result": result}, sort_keys=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(blob)
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return p


#: Relative cost of a task's mode (MPC asks the controller 24 times a day, the others once).
_MODE_COST = {"mpc": 12.0, "day_ahead": 1.0, "perfect": 1.0, "no_dr": 0.8}
#: Extra factor for runs with 3 or more whole-group (on/off) PV groups: their coupled days are the hardest
#: MILPs of the reproduction (tens of seconds where individual PV takes a fraction of one).
_ONOFF_PV_COST = 20.0


def cost_rank(task: Task) -> float:
    """A rough relative cost of ``task`` (for submitting the longest tasks first) [-].

    Closed loops cost about (mode factor) x days x (penetration + 0.1), times :data:`_ONOFF_PV_COST` with 3
    or more on/off PV groups (factors from the year runs of docs/benchmarks.md: an MPC year about 12
    perfect-forecast years); load-correlation steps are a power flow each (the no-DR schedule is memoised
    per worker).
    """
    p = task.params
    days = sum(n for _, n in task.blocks)
    if task.kind != "loop":
        return 0.01 * days
    cost = _MODE_COST.get(str(p.get("mode")), 1.0) * days * (float(p.get("penetration", 0.0)) + 0.1)
    n_pv = int(p.get("n_pv_groups", 20))
    if 3 <= n_pv < 20 and p.get("pv_control", "auto") in ("auto", "on_off"):
        cost *= _ONOFF_PV_COST
    return cost


class CachedRunner:
    """Runs batches of tasks through an engine, skipping those already in the cache.

    Parameters
    ----------
    engine : an engine of :mod:`plant_sim.reproduce.engine` (``map``; ``submit``/``wait_first`` for
        :class:`plant_sim.reproduce.queue.TaskQueue`).
    cache : the result cache, or ``None`` for no caching.
    fn : the task function, ``fn(task) -> result`` (the reproduction's:
        ``functools.partial(plant_sim.reproduce.runner.run_task, client_factory=...)``).
    on_done : called as ``on_done(task, result, cached)`` for every task of every batch.

    Attributes
    ----------
    n_run, n_cached : tasks executed / taken from the cache so far [-].
    """

    def __init__(
        self,
        engine,
        cache: ResultCache | None,
        fn: Callable[[Task], dict[str, Any]],
        on_done: Callable[[Task, dict[str, Any], bool], None] | None = None,
    ):
        self.engine, self.cache, self.fn, self.on_done = engine, cache, fn, on_done
        self.n_run = 0
        self.n_cached = 0

    def lookup(self, task: Task) -> dict[str, Any] | None:
        """The cached result of ``task`` (counted and reported as cached), or ``None``."""
        hit = self.cache.get(task) if self.cache is not None else None
        if hit is not None:
            self.n_cached += 1
            if self.on_done is not None:
                self.on_done(task, hit, True)
        return hit

    def record(self, task: Task, result: dict[str, Any]) -> None:
        """Store a freshly computed result (counted and reported as run)."""
        if self.cache is not None:
            self.cache.put(task, result)
        self.n_run += 1
        if self.on_done is not None:
            self.on_done(task, result, False)

    def run(self, tasks: Sequence[Task]) -> list[dict[str, Any]]:
        """Results of ``tasks`` in order; duplicates run once, cached ones not at all."""
        results: dict[Task, dict[str, Any]] = {}
        missing: list[Task] = []
        for t in tasks:
            if t in results or t in missing:
                continue
            hit = self.lookup(t)
            if hit is not None:
                results[t] = hit
            else:
                missing.append(t)
        if missing:
            missing.sort(key=cost_rank, reverse=True)  # longest first: no long task left alone at the end
            for t, r in zip(missing, self.engine.map(self.fn, missing, self.record), strict=True):
                results[t] = r
        return [results[t] for t in tasks]
