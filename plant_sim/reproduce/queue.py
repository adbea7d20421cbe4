"""A priority queue of tasks in front of an engine: what runs next is decided here, as results arrive.

The reproduction has independent runs (sweeps) and chains (a hosting-capacity search round needs the
previous round's outcomes; Table II at the DR hosting capacity needs the search's answer). Sending whole
rounds and waiting for each leaves workers idle; this queue instead keeps exactly one task per worker
running, always the most urgent waiting one (lowest ``priority``, then the longest by
:func:`plant_sim.reproduce.cache.cost_rank`), and calls a group's callback as soon as all its tasks are
done, so a chain adds its next tasks while the sweeps keep the other workers busy. A task asked for again
by a more urgent group (a search point that is also a sweep point) moves up to that group's priority; it
still runs once.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from plant_sim.reproduce.cache import CachedRunner, cost_rank
from plant_sim.reproduce.scenarios import Task

Done = Callable[[list[dict[str, Any]]], None]


@dataclass
class _Group:
    tasks: list[Task]
    done: Done
    left: set[Task] = field(default_factory=set)


class TaskQueue:
    """Run groups of tasks through ``runner`` (its cache, task function and engine) by priority.

    Parameters
    ----------
    runner : the cached runner; results are cached and reported through it as they arrive.
    in_flight : tasks running at once (default: the engine's workers) [-].
    """

    def __init__(self, runner: CachedRunner, in_flight: int | None = None):
        self.runner = runner
        self.in_flight = max(1, in_flight or int(getattr(runner.engine, "n_workers", 1)))
        self._heap: list[tuple[int, float, int, Task]] = []
        self._seq = itertools.count()
        self._results: dict[Task, dict[str, Any]] = {}
        self._queued: dict[Task, int] = {}  # waiting or running tasks -> their most urgent priority
        self._started: set[Task] = set()
        self._waiting: dict[Task, list[_Group]] = {}
        self._running: dict[object, Task] = {}
        self._ready: list[_Group] = []

    def add(self, tasks: Sequence[Task], priority: int, done: Done) -> None:
        """Queue ``tasks``; ``done(results in task order)`` is called once all of them have finished.

        Cached and already finished tasks count as finished at once; a task queued or running for
        another group is not run twice. ``done`` may add further groups.
        """
        group = _Group(list(tasks), done)
        for t in group.tasks:
            if t in self._results or t in group.left:
                continue
            hit = None if t in self._queued else self.runner.lookup(t)
            if hit is not None:
                self._results[t] = hit
                continue
            group.left.add(t)
            self._waiting.setdefault(t, []).append(group)
            if t not in self._queued or (t not in self._started and priority < self._queued[t]):
                self._queued[t] = priority  # an older, less urgent heap entry is skipped when popped
                heapq.heappush(self._heap, (priority, -cost_rank(t), next(self._seq), t))
        if not group.left:
            self._ready.append(group)

    def run(self) -> None:
        """Until every group (and every group their callbacks add) is done."""
        engine = self.runner.engine
        while True:
            while self._ready:
                g = self._ready.pop(0)
                g.done([self._results[t] for t in g.tasks])
            while self._heap and len(self._running) < self.in_flight:
                *_, t = heapq.heappop(self._heap)
                if t in self._started:
                    continue
                self._started.add(t)
                self._running[engine.submit(self.runner.fn, t)] = t
            if not self._running:
                if self._ready:
                    continue
                return
            for f in engine.wait_first(list(self._running)):
                t = self._running.pop(f)
                result = f.result()
                self._results[t] = result
                self.runner.record(t, result)
                for g in self._waiting.pop(t, []):
                    g.left.discard(t)
                    if not g.left:
                        self._ready.append(g)
