"""Hosting-capacity searches: the highest penetration that passes a test, within a stated resolution.

Two searches, both written as generators that ``yield`` a batch of penetrations (evaluated in parallel)
and receive the batch's outcomes, so the pipeline can interleave several searches with other runs:

:func:`k_section`
    For a test that is monotone in penetration: load correlation (no control; the EWHs' no-DR schedule
    does not depend on PV, so more PV raises every node's voltage in every minute). Bisection generalised
    to ``k`` points per round: the bracket between the highest passing and the lowest failing point
    shrinks by ``k + 1`` per round instead of 2. The first round ends on the upper end, so an upper end
    that passes is found (the capacity is then reported as "at least" that).

:func:`scan_refine`
    For tests that need not be monotone: the closed loop with DR (the controller, the guard and the
    heaters' state all respond to the PV). Several criteria are judged on the same runs. A scan on a grid
    (``step``) from a lower start runs upward until every criterion has failed and a margin past the
    highest of those first failures is covered; then each criterion's bracket (the highest passing point
    below its lowest failing one, and that failing point) is refined by k-section until it is no wider than
    ``resolution``. Every outcome of every point counts for every criterion, and brackets are recomputed
    from all evaluated points each round. A criterion that fails at the start goes below it: one scan step
    down per point until a point passes (zero penetration passes by definition). The reported value is the
    highest passing point below the lowest failing one; a pass above a failing point is listed and flags the
    criterion as non-monotone.

:func:`drive` runs either generator against a plain function (tests, one-off searches).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Slack on comparisons of penetrations (they are rounded to 1e-6) [-].
_EPS = 1e-9


# ---------------------------------------------------------------------------------- monotone search
@dataclass
class SearchResult:
    """Outcome of a :func:`k_section` search.

    Attributes
    ----------
    value : highest penetration that passed (the hosting capacity within ``resolution``) [-].
    lo, hi : final bracket: ``lo`` passed, ``hi`` failed (``hi = inf`` when the upper end passed) [-].
    rounds : rounds of parallel evaluations [-].
    history : ``(penetration, passed)`` in evaluation order.
    capped : the upper end of the first bracket passed (the capacity is at least ``value``).
    """

    value: float
    lo: float
    hi: float
    rounds: int
    history: list[tuple[float, bool]] = field(default_factory=list)
    capped: bool = False

    @property
    def passes_above_failure(self) -> list[float]:
        """Passing penetrations above the lowest failing one [-] (empty for a monotone outcome)."""
        return passes_above_failure(self.history)

    def to_dict(self) -> dict[str, Any]:
        above = self.passes_above_failure
        return {
            "method": "k_section",
            "value_pct": 100.0 * self.value,
            "lo_pct": 100.0 * self.lo,
            "hi_pct": None if not np.isfinite(self.hi) else 100.0 * self.hi,
            "resolution_pct": None if not np.isfinite(self.hi) else 100.0 * (self.hi - self.lo),
            "rounds": self.rounds,
            "capped": self.capped,
            "non_monotone": bool(above),
            "passes_above_failure_pct": [100.0 * p for p in above],
            "history": [{"penetration_pct": 100.0 * p, "passed": bool(ok)} for p, ok in self.history],
        }


def passes_above_failure(history: Sequence[tuple[float, bool]]) -> list[float]:
    """Penetrations that passed although a lower one failed, ascending [-].

    Parameters
    ----------
    history : ``(penetration, passed)`` pairs in any order [-].
    """
    fails = [p for p, ok in history if not ok]
    if not fails:
        return []
    first = min(fails)
    return sorted({p for p, ok in history if ok and p > first + _EPS})


def k_section(
    lo: float, hi: float, resolution: float, k: int = 2, digits: int = 6
) -> Generator[list[float], list[bool], SearchResult]:
    """Generator form of the monotone search: ``yield`` a batch of penetrations, receive their pass flags.

    Parameters
    ----------
    lo : lower end, assumed to pass (e.g. 0 PV) [-].
    hi : upper end of the first bracket [-].
    resolution : stop when ``hi - lo <= resolution`` [-].
    k : penetrations evaluated per round (the number of workers) [-].
    digits : penetrations are rounded to this many decimals (stable cache keys) [-].

    Returns
    -------
    SearchResult
        As the generator's return value (``StopIteration.value``).
    """
    if not (hi > lo and resolution > 0 and k >= 1):
        raise ValueError(f"need hi > lo, resolution > 0, k >= 1; got {lo}, {hi}, {resolution}, {k}")
    history: list[tuple[float, bool]] = []
    rounds = 0
    hi_failed = np.inf
    points = [lo + (hi - lo) * (i + 1) / k for i in range(k)]  # the first round ends on ``hi``
    while True:
        batch = sorted({round(p, digits) for p in points if lo < round(p, digits) < hi_failed})
        if not batch:
            batch = [round(0.5 * (lo + hi_failed), digits)]
        passed = list((yield batch))
        if len(passed) != len(batch):
            raise ValueError(f"got {len(passed)} outcomes for {len(batch)} points")
        rounds += 1
        history.extend(zip(batch, (bool(x) for x in passed), strict=True))
        fails = [p for p, ok in zip(batch, passed, strict=True) if not ok]
        hi_failed = min([hi_failed, *fails])
        oks = [p for p, ok in zip(batch, passed, strict=True) if ok and p < hi_failed]
        lo = max([lo, *oks])
        if not np.isfinite(hi_failed):  # every point up to the upper end passed
            return SearchResult(lo, lo, np.inf, rounds, history, capped=True)
        if hi_failed - lo <= resolution:
            return SearchResult(lo, lo, hi_failed, rounds, history)
        points = [lo + (hi_failed - lo) * (i + 1) / (k + 1) for i in range(k)]


# ------------------------------------------------------------------------------ non-monotone search
@dataclass
class CriterionBracket:
    """Where one criterion of a :func:`scan_refine` search stands (or ended).

    Attributes
    ----------
    value : highest passing penetration below the lowest failing one [-] (the search's floor, 0, when no
        evaluated point below the lowest failure passed).
    hi : lowest failing penetration [-] (``inf``: no point failed, the capacity is at least ``value``).
    passes_above_failure : passing penetrations above ``hi``, ascending [-].
    """

    value: float
    hi: float
    passes_above_failure: list[float] = field(default_factory=list)

    @property
    def capped(self) -> bool:
        """No evaluated point failed: the capacity is at least ``value``."""
        return not math.isfinite(self.hi)

    @property
    def non_monotone(self) -> bool:
        """A point passed above a failing one."""
        return bool(self.passes_above_failure)

    @property
    def width(self) -> float:
        """``hi - value`` [-] (``inf`` when capped)."""
        return self.hi - self.value

    def to_dict(self, floor: float = 0.0) -> dict[str, Any]:
        return {
            "value_pct": 100.0 * self.value,
            "lo_pct": 100.0 * self.value,
            "hi_pct": None if self.capped else 100.0 * self.hi,
            "bracket_pct": None if self.capped else 100.0 * self.width,
            "capped": self.capped,
            "value_is_floor": bool(self.value <= floor + _EPS),
            "non_monotone": self.non_monotone,
            "passes_above_failure_pct": [100.0 * p for p in self.passes_above_failure],
        }


def criterion_bracket(
    outcomes: Mapping[float, Mapping[str, bool]], criterion: str, floor: float = 0.0
) -> CriterionBracket:
    """The bracket of ``criterion`` from every evaluated point (pure).

    Parameters
    ----------
    outcomes : penetration -> {criterion: passed} [-].
    criterion : the criterion's name.
    floor : penetration that passes by definition without being evaluated (zero PV) [-].

    Returns
    -------
    CriterionBracket
        ``value`` = highest passing point below the lowest failing one (``floor`` if none), ``hi`` = the
        lowest failing point (``inf`` if none), and the passes above it.
    """
    points = sorted(outcomes)
    fails = [p for p in points if not outcomes[p][criterion]]
    hi = fails[0] if fails else math.inf
    below = [p for p in points if outcomes[p][criterion] and p < hi]
    above = [p for p in points if outcomes[p][criterion] and p > hi]
    return CriterionBracket(max([floor, *below]), hi, above)


@dataclass
class ScanResult:
    """Outcome of a :func:`scan_refine` search.

    Attributes
    ----------
    criteria : criterion -> its final bracket (``value`` is that criterion's hosting capacity).
    history : ``(penetration, {criterion: passed})`` in evaluation order.
    rounds : rounds of parallel evaluations, ``scan_rounds`` of them on the scan grid [-].
    start, step, floor : the search's parameters [-].
    resolution : criterion -> the width its bracket was refined to [-].
    """

    criteria: dict[str, CriterionBracket]
    history: list[tuple[float, dict[str, bool]]]
    rounds: int
    scan_rounds: int
    start: float
    step: float
    resolution: dict[str, float]
    floor: float = 0.0

    @property
    def non_monotone(self) -> bool:
        """Any criterion passed somewhere above one of its failing points."""
        return any(b.non_monotone for b in self.criteria.values())

    def value(self, criterion: str) -> float:
        """The hosting capacity of ``criterion`` [-]."""
        return self.criteria[criterion].value

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": "scan_refine",
            "start_pct": 100.0 * self.start,
            "scan_step_pct": 100.0 * self.step,
            "resolution_pct": {name: 100.0 * r for name, r in self.resolution.items()},
            "rounds": self.rounds,
            "scan_rounds": self.scan_rounds,
            "points": len(self.history),
            "non_monotone": self.non_monotone,
            "criteria": {
                name: {**b.to_dict(self.floor), "resolution_pct": 100.0 * self.resolution[name]}
                for name, b in self.criteria.items()
            },
            "history": [{"penetration_pct": 100.0 * p, "passed": dict(ok)} for p, ok in sorted(self.history)],
        }


def scan_grid(start: float, step: float, hi: float, align: bool = True) -> list[float]:
    """The scan points: ``start``, then every ``step`` up to ``hi`` (``hi`` itself included) [-].

    With ``align`` the points after ``start`` are multiples of ``step`` (so they coincide with round
    penetrations, e.g. a losses grid), skipping a multiple closer than a quarter step to ``start``.
    """
    if not (step > 0 and hi >= start >= 0):
        raise ValueError(f"need step > 0 and hi >= start >= 0; got {start}, {step}, {hi}")
    pts = [start]
    if align:
        n = math.floor(start / step + _EPS) + 1
        n += int(n * step - start < 0.25 * step)
        nxt = [m * step for m in range(n, math.floor(hi / step + _EPS) + 1)]
    else:
        nxt = [start + m * step for m in range(1, math.floor((hi - start) / step + _EPS) + 1)]
    pts.extend(x for x in nxt if x < hi - _EPS)
    if hi > pts[-1] + _EPS:
        pts.append(hi)
    return pts


def scan_refine(
    criteria: Sequence[str],
    start: float,
    step: float,
    hi: float,
    resolution: float | Mapping[str, float],
    k: int = 2,
    margin_steps: int = 1,
    align: bool = True,
    floor: float = 0.0,
    accelerate: bool = True,
    digits: int = 6,
) -> Generator[list[float], list[Mapping[str, bool]], ScanResult]:
    """Generator form of the non-monotone search (see the module docstring).

    Parameters
    ----------
    criteria : names of the criteria judged on every point.
    start : lowest scan point (e.g. the DACHCZ hosting capacity) [-].
    step : scan step [-].
    hi : highest scan point [-]; a criterion that passes up to it is capped.
    resolution : stop refining a criterion when its bracket is no wider [-]; one value, or one per
        criterion.
    k : points per round of a refinement or the scan (the number of workers) [-].
    margin_steps : scan steps evaluated past the highest first failure of the criteria [-].
    align : scan points after ``start`` on multiples of ``step`` (:func:`scan_grid`).
    floor : penetration that passes by definition (zero PV: no rise, nothing to shed) [-].
    accelerate : past the margin beyond the first criterion's first failure (the headline criterion), the
        scan doubles its step from point to point while other criteria still pass (up to ``hi``), so a
        criterion that fails much later or never costs a few points; its bracket is then refined as any
        other.
    digits : penetrations are rounded to this many decimals (stable cache keys) [-].

    Yields
    ------
    list of float
        The next batch of penetrations, ascending; send back one ``{criterion: passed}`` per point.

    Returns
    -------
    ScanResult
        As the generator's return value (``StopIteration.value``).
    """
    names = list(criteria)
    if not names or len(set(names)) != len(names):
        raise ValueError(f"need distinct criteria, got {names}")
    res = {c: float(resolution[c] if isinstance(resolution, Mapping) else resolution) for c in names}
    if not (min(res.values()) > 0 and k >= 1 and margin_steps >= 0 and start > floor):
        raise ValueError(
            f"need resolution > 0, k >= 1, margin_steps >= 0, start > floor; got {resolution}, {k}, "
            f"{margin_steps}, {start}, {floor}"
        )
    grid = [round(p, digits) for p in scan_grid(start, step, hi, align)]
    top = grid[-1]
    outcomes: dict[float, dict[str, bool]] = {}
    history: list[tuple[float, dict[str, bool]]] = []
    rounds = scan_rounds = 0

    def evaluate(batch: list[float]):
        nonlocal rounds
        got = list((yield batch))
        if len(got) != len(batch):
            raise ValueError(f"got {len(got)} outcomes for {len(batch)} points")
        for p, ok in zip(batch, got, strict=True):
            flags = {c: bool(ok[c]) for c in names}
            outcomes[p] = flags
            history.append((p, flags))
        rounds += 1

    def brackets() -> dict[str, CriterionBracket]:
        return {c: criterion_bracket(outcomes, c, floor) for c in names}

    # Scan upward until every criterion has failed and the margin past the last first failure is covered.
    last, doubling = -math.inf, 1
    while True:
        b = brackets()
        failed = [x.hi for x in b.values() if not x.capped]
        reach = max(failed) + margin_steps * step + _EPS if failed else math.inf
        lead = b[names[0]].hi + margin_steps * step + _EPS  # inf while the first criterion passes
        batch: list[float] = []
        p = last
        while len(batch) < k and p < top - _EPS:
            nxt = next(g for g in grid if g > p + _EPS)
            if len(failed) == len(names) and nxt > reach:
                break
            if accelerate and nxt > lead:
                doubling *= 2
                nxt = min(round(p + doubling * step, digits), top)
            batch.append(nxt)
            p = nxt
        if not batch:
            break
        yield from evaluate(batch)
        last = batch[-1]
        scan_rounds += 1

    # Refine every criterion's bracket; a criterion with no pass below its first failure steps down.
    while True:
        todo: set[float] = set()
        for name, br in brackets().items():
            resolution_c = res[name]
            if br.capped or br.width <= resolution_c + _EPS:
                continue
            if br.value <= floor + _EPS and br.hi - step > floor + resolution_c:
                pts = [br.hi - j * step for j in range(1, k + 1)]
                pts = [p for p in pts if p > floor + _EPS]
            else:
                pts = [br.value + br.width * j / (k + 1) for j in range(1, k + 1)]
            todo.update(round(p, digits) for p in pts)
        batch = sorted(p for p in todo if p not in outcomes and p > floor + _EPS)
        if not batch:
            break
        yield from evaluate(batch)

    return ScanResult(brackets(), history, rounds, scan_rounds, start, step, res, floor)


def drive(gen: Generator[list[float], Any, Any], evaluate: Callable[[list[float]], Sequence[Any]]) -> Any:
    """Run a search generator with ``evaluate(penetrations) -> outcomes`` (one call per round).

    Returns the generator's result (:class:`SearchResult` or :class:`ScanResult`).
    """
    try:
        points = next(gen)
        while True:
            points = gen.send(list(evaluate(points)))
    except StopIteration as stop:
        return stop.value


def search(
    passes: Callable[[Sequence[float]], Sequence[bool]],
    lo: float,
    hi: float,
    resolution: float,
    k: int = 2,
) -> SearchResult:
    """Drive :func:`k_section` with ``passes(penetrations) -> pass flags`` (one call per round)."""
    return drive(k_section(lo, hi, resolution, k), passes)
