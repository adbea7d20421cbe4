"""Task definitions, the three variants of the reproduction and the content hash of a task.

A :class:`Task` is one independent run: a closed loop (``kind="loop"``) over one or more blocks of
contiguous days, a power-flow-only load-correlation study (``kind="load_correlation"``) or the derivation
of the backflow limit ``p_min_kw`` (``kind="backflow_limit"``). It is a small,
hashable, picklable value, so the same object is sent to a local process pool or a remote Dask cluster
and names its own cache entry: :func:`task_key` hashes the task's content with :func:`code_version`.

The variants (:class:`Variant`) fix the days and the sweep points:

========= =============================================================================================
full      the whole kept year as one block; every sweep point; 3 forecast seeds
quick     1 week per season for the sweeps, each season's 3 sunniest-centred days for the hosting
          searches (:func:`season_weeks`), the April and July weeks for Table II; fewer points; 2 seeds
smoke     two June days; 2-3 points per sweep; coarse searches (CI only, the numbers mean little)
========= =============================================================================================
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from plant_sim.timebase import MINUTES_PER_DAY

#: The penetration of the grouping and forecast studies (paper V.B, V.D) [-].
STUDY_PENETRATION = 0.7

KINDS = ("loop", "load_correlation", "backflow_limit")

#: Scenario fields a task may set (the rest keep :class:`plant_sim.loop.closed_loop.Scenario`'s defaults).
#: ``solver_mip_max_nodes`` is not a ``Scenario`` field but a setting of the task's controller service
#: (:class:`api.settings.Settings`), the solver's work limit.
SCENARIO_FIELDS = (
    "mode",
    "penetration",
    "p_min_kw",
    "p_max_kw",
    "n_ewh_groups",
    "n_pv_groups",
    "pv_control",
    "c_sw_eur",
    "c_shed_eur_per_kwh",
    "seed",
    "guard",
    "ewh_demand_kwh_per_household_day",
    "ewh_p_rated_kw",
    "ewh_storage_h",
    "ewh_hot_water_season",
    "p_min_quantile",
    "deadline_s",
    "solver_mip_max_nodes",
    "controller_mode",
    "p_min_head_kw",
    "draw_forecast",
    "uncertainty",
    "n_scenarios",
    "chance_level",
    "pv_shed_mode",
)

_PACKAGE_ROOT = Path(__file__).resolve().parents[2]
#: Source trees whose code decides a task's numbers (the report and plotting code do not).
_CODE_DIRS = ("controller", "api", "plant_sim")
#: Code that decides no number, as path prefixes: the plots and the minute-file I/O.
_CODE_EXCLUDE = ("plant_sim/plots/", "plant_sim/loop/loop_io.py")
#: Of the reproduction package only the runner decides a task's numbers (a task's content is hashed itself).
_REPRODUCE_DIR = "plant_sim/reproduce/"
_REPRODUCE_KEEP = ("plant_sim/reproduce/runner.py",)
_DATA_GLOBS = (
    "plant_sim/data/*.npz",
    "plant_sim/data/*.json",
    "plant_sim/data/*.csv",
    "plant_sim/data/feeders/*",
)


@dataclass(frozen=True)
class Task:
    """One independent run of the reproduction.

    Attributes
    ----------
    kind : ``"loop"`` (closed loop through the in-process controller), ``"load_correlation"``
        (EWHs on the no-DR schedule, guard off, PV at ``penetration``: power flow only) or
        ``"backflow_limit"`` (``p_min_kw`` derived with the no-DR schedule); see
        :mod:`plant_sim.reproduce.runner`.
    scenario : sorted ``(name, value)`` pairs of :data:`SCENARIO_FIELDS` [units as in ``Scenario``].
    blocks : ``(start_day, n_days)`` runs of contiguous kept days; each block starts from the seeded
        initial SoC [-].
    data_seed : seed of the reference year's minute disaggregation [-].
    pv_minute_model : how the reference year's PV is spread to minutes and buses
        (:data:`plant_sim.inputs.pv_minute.PV_MINUTE_MODELS`).
    feeder : the feeder simulated, as its feeder file's compact JSON text (so the task's hash covers it);
        ``""``: the reference feeder. The embedded year is mapped onto its households
        (:func:`plant_sim.inputs.reference_data.load_reference_year`).
    data : the user's own time series
        (:meth:`plant_sim.inputs.feeder_year.UserFiles.to_text`: paths and SHA-256 digests, so the hash
        covers their content); ``""``: the embedded year.
    """

    kind: str
    scenario: tuple[tuple[str, object], ...]
    blocks: tuple[tuple[int, int], ...]
    data_seed: int = 0
    pv_minute_model: str = "wvm"
    feeder: str = ""
    data: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        unknown = sorted(k for k, _ in self.scenario if k not in SCENARIO_FIELDS)
        if unknown:
            raise ValueError(f"unknown scenario fields: {unknown}")
        if not self.blocks or any(n < 1 or s < 0 for s, n in self.blocks):
            raise ValueError(f"blocks must be non-empty (start_day >= 0, n_days >= 1), got {self.blocks}")

    @property
    def params(self) -> dict[str, Any]:
        """The scenario fields as a dict."""
        return dict(self.scenario)

    def to_dict(self) -> dict[str, Any]:
        return (
            {
                "kind": self.kind,
                "scenario": {k: list(v) if isinstance(v, tuple) else v for k, v in self.params.items()},
                "blocks": [list(b) for b in self.blocks],
                "data_seed": self.data_seed,
                "pv_minute_model": self.pv_minute_model,
            }
            | ({"feeder": self.feeder} if self.feeder else {})
            | ({"data": self.data} if self.data else {})
        )

    def label(self) -> str:
        """A short human-readable name (progress bars, logs)."""
        p = self.params
        bits = [self.kind if self.kind != "loop" else str(p.get("mode", "?"))]
        if "penetration" in p:
            bits.append(f"{100 * float(p['penetration']):.2f}%")
        for k in ("n_ewh_groups", "n_pv_groups", "c_sw_eur", "seed"):
            if k in p:
                bits.append(f"{k}={p[k]}")
        return " ".join(bits)


def make_task(
    kind: str,
    blocks: tuple[tuple[int, int], ...],
    data_seed: int = 0,
    pv_minute_model: str = "wvm",
    feeder: str = "",
    data: str = "",
    **scenario: Any,
) -> Task:
    """Build a :class:`Task`; penetrations are rounded to 1e-6 so that searches hit the cache exactly."""
    if "penetration" in scenario:
        scenario["penetration"] = round(float(scenario["penetration"]), 6)
    if "c_sw_eur" in scenario:
        scenario["c_sw_eur"] = float(scenario["c_sw_eur"])
    if "p_min_head_kw" in scenario:
        scenario["p_min_head_kw"] = tuple(round(float(x), 9) for x in scenario["p_min_head_kw"])
    return Task(
        kind,
        tuple(sorted(scenario.items())),
        cast("tuple[tuple[int, int], ...]", tuple(tuple(b) for b in blocks)),
        data_seed,
        pv_minute_model,
        feeder,
        data,
    )


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _decides_numbers(rel: str) -> bool:
    if rel.startswith(_CODE_EXCLUDE):
        return False
    return not rel.startswith(_REPRODUCE_DIR) or rel in _REPRODUCE_KEEP


def code_version(root: Path | None = None) -> str:
    """SHA-256 over the source files and data that decide a task's numbers.

    Every ``*.py`` under ``controller/``, ``api/`` and ``plant_sim/`` (except the plotting, the
    minute-file I/O and, of ``plant_sim/reproduce/``, everything but the runner) and the embedded data
    files. Any edit to the physics, the controller or the data changes it, so cached results of older code
    are never reused.
    """
    base = Path(root) if root is not None else _PACKAGE_ROOT
    files: list[Path] = []
    for d in _CODE_DIRS:
        files.extend(p for p in (base / d).rglob("*.py") if _decides_numbers(p.relative_to(base).as_posix()))
    for pattern in _DATA_GLOBS:
        files.extend(p for p in base.glob(pattern) if p.is_file())
    h = hashlib.sha256()
    for p in sorted(set(files)):
        h.update(p.relative_to(base).as_posix().encode())
        h.update(_file_digest(p).encode())
    return h.hexdigest()


def task_key(task: Task, version: str) -> str:
    """Content hash of ``task`` under code ``version`` (hex SHA-256); of a task's user files only their
    digests count, so moved or renamed files with the same content hit the same cache entries."""
    d = task.to_dict()
    if "data" in d:
        d["data"] = json.loads(d["data"]).get("sha256", d["data"])
    blob = json.dumps({"task": d, "code": version}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


# ------------------------------------------------------------------------------------------- variants
@dataclass(frozen=True)
class Variant:
    """Days and sweep points of one variant of the reproduction.

    Attributes
    ----------
    name : ``"full"``, ``"quick"`` or ``"smoke"``.
    blocks : ``(start_day, n_days)`` runs of kept days the sweeps, the losses and Table II simulate.
    search_blocks : the days of the hosting-capacity searches (the quick variant takes the days that bind
        the hosting capacity: each season's sunniest).
    forecast_blocks : the days of Table II (MPC asks the controller 24 times a day: the costliest runs).
    backflow_blocks : the days the backflow limit ``p_min_kw`` is derived from (full: the whole year;
        quick: its sweep weeks and search days; smoke: its two days).
    resolution_pct : width of the final bracket of the load-correlation searches and of the headline DR
        criterion [percentage points].
    secondary_resolution_pct : the same for the headline configuration's voltage-only and
        without-curtailment DR numbers [percentage points].
    scan_step_pct : step of the DR searches' scan (from the DACHCZ capacity up) [percentage points].
    scan_margin_steps : scan steps evaluated past the highest first failure of the DR criteria [-].
    sensitivity_resolution_pct, sensitivity_scan_step_pct, sensitivity_margin_steps : the same for the
        DR searches of the sensitivity configurations (other PV minute models, other flexible energy),
        coarser to keep the run within its time budget.
    controller_modes : the controller modes compared by default (``pvdr reproduce --controller-modes``
        overrides): every mode in the quick and smoke variants; the full variant runs the paper's mode
        alone, since a feeder-aware mode's year-long DR search takes it past its 60-minute budget
        (``voltage``: its whole-day solves with a rise row per bus; ``feeder_heads``: about ten more
        minutes; docs/reproduction.md).
    best_mode_studies : run the grouping, the switching penalty and Table II at 70 % also in the best
        controller mode when it is not the paper's (``pvdr reproduce --best-mode-studies`` overrides): on
        in the smoke variant; off in the quick and full variants, where a feeder-aware mode's year (or
        weeks) of these runs would take the run far past its time budget (docs/reproduction.md).
    mode_scan_step_pct, mode_resolution_pct : scan step and final bracket of the feeder-aware modes' DR
        searches [percentage points]; ``None``: the sensitivity configurations' values.
    search_hi_pct : upper end of the searches [%].
    loss_penetrations_pct : penetrations of the losses figure [%].
    n_groups : numbers of EWH / PV groups of the grouping figures [-].
    c_sw_eur : switching penalties [EUR per action].
    forecast_seeds : seeds of the forecast errors (and initial SoC) of Table II at 70 % [-].
    forecast_seeds_at_dr : the same for Table II at the DR hosting capacity [-].
    uncertainty_blocks : the days of the forecast-uncertainty comparison (Table II per uncertainty mode and
        hot-water demand; ``pvdr reproduce --forecast-uncertainty``); ``()``: ``forecast_blocks``.
    uncertainty_seeds : its forecast-error seeds [-].
    """

    name: str
    blocks: tuple[tuple[int, int], ...]
    search_blocks: tuple[tuple[int, int], ...]
    forecast_blocks: tuple[tuple[int, int], ...]
    backflow_blocks: tuple[tuple[int, int], ...]
    resolution_pct: float = 0.5
    secondary_resolution_pct: float = 1.0
    scan_step_pct: float = 2.5
    scan_margin_steps: int = 1
    sensitivity_resolution_pct: float = 1.0
    sensitivity_scan_step_pct: float = 5.0
    sensitivity_margin_steps: int = 0
    controller_modes: tuple[str, ...] = ("transformer", "feeder_heads", "voltage")
    best_mode_studies: bool = False
    mode_scan_step_pct: float | None = None
    mode_resolution_pct: float | None = None
    search_hi_pct: float = 100.0
    loss_penetrations_pct: tuple[float, ...] = (0, 10, 20, 24, 30, 40, 50, 60, 70, 80)
    n_groups: tuple[int, ...] = (1, 2, 5, 20)
    c_sw_eur: tuple[float, ...] = (0.0, 0.03, 0.1, 0.3, 1.0, 3.0)
    forecast_seeds: tuple[int, ...] = (0, 1, 2)
    forecast_seeds_at_dr: tuple[int, ...] = (0,)
    uncertainty_blocks: tuple[tuple[int, int], ...] = ()
    uncertainty_seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    notes: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for key in ("blocks", "search_blocks", "forecast_blocks", "backflow_blocks", "uncertainty_blocks"):
            d[key] = [list(b) for b in getattr(self, key)]
        return d


def season_weeks(day_start: np.ndarray, pv_p_kw_per_kwp: np.ndarray, days_per_block: int = 7):
    """One block of ``days_per_block`` kept days per season, centred on the season's sunniest day.

    Seasons are meteorological (DJF, MAM, JJA, SON). The sunniest day (most PV energy) of each season is
    where the voltage rise and the surplus peak, so the hosting-capacity searches of the quick variant see
    the days that bind them; the neighbouring days give ordinary weather around it.

    Parameters
    ----------
    day_start : (D,) start of each kept day (datetime64).
    pv_p_kw_per_kwp : (D * 1440,) PV output per kWp [kW/kWp].
    days_per_block : length of each block [days].

    Returns
    -------
    tuple of (start_day, n_days), sorted by start day.
    """
    n_days = len(day_start)
    daily = np.asarray(pv_p_kw_per_kwp, dtype=float).reshape(n_days, MINUTES_PER_DAY).sum(axis=1)
    month = day_start.astype("datetime64[M]").astype(int) % 12 + 1
    season = {12: 0, 1: 0, 2: 0, 3: 1, 4: 1, 5: 1, 6: 2, 7: 2, 8: 2, 9: 3, 10: 3, 11: 3}
    s_of_day = np.array([season[int(m)] for m in month])
    blocks = []
    for s in range(4):
        days = np.flatnonzero(s_of_day == s)
        if days.size == 0:
            continue
        best = int(days[np.argmax(daily[days])])
        start = min(max(best - days_per_block // 2, 0), n_days - days_per_block)
        blocks.append((start, days_per_block))
    blocks.sort()
    merged: list[tuple[int, int]] = []
    for s, n in blocks:  # overlapping blocks (short data) merge
        if merged and s < merged[-1][0] + merged[-1][1]:
            ps, pn = merged[-1]
            merged[-1] = (ps, max(ps + pn, s + n) - ps)
        else:
            merged.append((s, n))
    return tuple(merged)


def merge_blocks(*block_sets: tuple[tuple[int, int], ...]) -> tuple[tuple[int, int], ...]:
    """The union of ``(start_day, n_days)`` blocks as sorted, non-overlapping, non-adjacent blocks."""
    merged: list[tuple[int, int]] = []
    for s, n in sorted(b for blocks in block_sets for b in blocks):
        if merged and s <= merged[-1][0] + merged[-1][1]:
            ps, pn = merged[-1]
            merged[-1] = (ps, max(ps + pn, s + n) - ps)
        else:
            merged.append((s, n))
    return tuple(merged)


def day_near(day_start: np.ndarray, month: int, day: int) -> int:
    """Index of the kept day closest to ``month``/``day`` of the data's first year [-]."""
    year0 = int(day_start[0].astype("datetime64[Y]").astype(int)) + 1970
    target = np.datetime64(f"{year0:04d}-{month:02d}-{day:02d}", "D")
    return int(np.argmin(np.abs(day_start.astype("datetime64[D]") - target).astype(int)))


def mid_season_blocks(day_start: np.ndarray, days_per_block: int = 4):
    """One block of ``days_per_block`` kept days from the 15th of January, April, July and October."""
    n = len(day_start)
    starts = sorted({min(day_near(day_start, m, 15), n - days_per_block) for m in (1, 4, 7, 10)})
    return tuple((s, days_per_block) for s in starts)


def make_variant(name: str, day_start: np.ndarray, pv_p_kw_per_kwp: np.ndarray) -> Variant:
    """The variant ``name`` (``full``, ``quick`` or ``smoke``) on the given year.

    The quick variant's sweeps run on one week per season (from the 15th of January, April, July,
    October), its searches on each season's three sunniest-centred days and Table II on the April and July
    weeks; with these days the quick variant stays within its 10-minute target (docs/reproduction.md).
    """
    whole = ((0, len(day_start)),)
    if name == "full":
        return Variant(
            "full",
            whole,
            whole,
            whole,
            whole,
            controller_modes=("transformer",),
            uncertainty_blocks=mid_season_blocks(day_start, 7)[1:3],
            notes=(
                "the whole kept year as one block; the forecast-uncertainty comparison on the weeks from the "
                "15th of April and July",
            ),
        )
    if name == "quick":
        weeks = mid_season_blocks(day_start, 7)
        sunny = season_weeks(day_start, pv_p_kw_per_kwp, 3)
        return Variant(
            "quick",
            weeks,
            sunny,
            tuple(b for b in weeks if b[0] in (day_near(day_start, 4, 15), day_near(day_start, 7, 15))),
            merge_blocks(weeks, sunny),
            search_hi_pct=80.0,
            mode_scan_step_pct=10.0,
            mode_resolution_pct=5.0,
            loss_penetrations_pct=(0, 20, 30, 40, 60, 80),
            n_groups=(1, 2, 5, 20),
            c_sw_eur=(0.0, 0.01, 0.03, 0.1, 0.3, 1.0),
            forecast_seeds=(0, 1),
            uncertainty_blocks=tuple(b for b in weeks if b[0] == day_near(day_start, 7, 15)),
            notes=(
                "sweeps and losses on one week per season (from the 15th of January, April, July, October); "
                "hosting-capacity searches on each season's sunniest day and its two neighbours (so the DR "
                "shed share of the available PV is that of sunny days, higher than the year's); p_min "
                "derived from those weeks and days; Table II on the April and July weeks; fewer sweep "
                "points; 2 forecast seeds; the forecast-uncertainty comparison on the July week",
            ),
        )
    if name == "smoke":
        block = ((min(day_near(day_start, 6, 20), len(day_start) - 2), 2),)
        return Variant(
            "smoke",
            block,
            block,
            block,
            block,
            resolution_pct=10.0,
            secondary_resolution_pct=10.0,
            scan_step_pct=20.0,
            sensitivity_resolution_pct=25.0,
            sensitivity_scan_step_pct=25.0,
            search_hi_pct=80.0,
            loss_penetrations_pct=(0, 40, 80),
            n_groups=(1, 20),
            c_sw_eur=(0.0, 0.1, 1.0),
            forecast_seeds=(0, 1),
            best_mode_studies=True,
            uncertainty_seeds=(0, 1),
            notes=("CI smoke test: two June days (p_min derived from them too), coarse searches",),
        )
    raise ValueError(f"variant must be full, quick or smoke, got {name!r}")
