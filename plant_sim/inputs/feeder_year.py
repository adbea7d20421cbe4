"""The year a study runs on a feeder: the embedded year mapped onto it, or the user's own files.

:class:`UserFiles` names a user's load, PV, price and hot-water files and carries their SHA-256
digests, so a study's cache key changes when a file's content does; :func:`year_on_feeder` builds the
:class:`~plant_sim.inputs.year.ReferenceYear` of either source for a feeder.

A year on another feeder takes tens of seconds to build (the per-bus minute PV above all). It is kept in
memory per process and, where the environment variable :data:`YEAR_CACHE_ENV` names a directory, on disk
there, so the worker processes of a study load the year the main process built instead of building it
again (:func:`plant_sim.reproduce.run.run_pipeline` sets it to a temporary folder for the run).
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from plant_sim.errors import DataIssue, DataValidationError
from plant_sim.inputs.year import ReferenceYear

if TYPE_CHECKING:
    from plant_sim.grid.feeder import Feeder

#: Days a hosting-capacity study's own files must span (first to last interval) [-].
YEAR_DAYS = 365
#: Environment variable naming a directory where built years are kept for the other processes of a study.
YEAR_CACHE_ENV = "PVDR_YEAR_CACHE_DIR"


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _digests(paths: list[str]) -> tuple[str, ...]:
    """SHA-256 of each file; an unreadable one is a :class:`DataValidationError` naming it."""
    out = []
    for p in paths:
        try:
            out.append(file_sha256(p))
        except OSError as exc:
            raise DataValidationError(
                [DataIssue(p, "", f"cannot read file: {exc.strerror or exc}")]
            ) from None
    return tuple(out)


@dataclass(frozen=True)
class UserFiles:
    """A user's own time series (formats in ``docs/data.md``), with the digest of each file.

    Attributes
    ----------
    load, pv, prices : absolute paths of the load, PV and price files (CSV or Parquet).
    hot_water : absolute path of the daily hot-water shape, or ``None`` (the embedded shape).
    sha256 : hex digests of the files, in the order load, pv, prices, hot_water (if given).
    """

    load: str
    pv: str
    prices: str
    hot_water: str | None = None
    sha256: tuple[str, ...] = ()

    @classmethod
    def of(
        cls,
        load: str | Path,
        pv: str | Path,
        prices: str | Path,
        hot_water: str | Path | None = None,
    ) -> UserFiles:
        """The files at these paths, digested now.

        Raises
        ------
        DataValidationError
            A file that does not exist, naming its option.
        """
        named = {"load": load, "pv": pv, "prices": prices, "hot water": hot_water}
        issues = [
            DataIssue(str(p), "", f"no such file (the {k} file)")
            for k, p in named.items()
            if p is not None and not Path(p).is_file()
        ]
        if issues:
            raise DataValidationError(issues)
        paths = [str(Path(p).resolve()) for p in (load, pv, prices)]
        hw = str(Path(hot_water).resolve()) if hot_water is not None else None
        return cls(paths[0], paths[1], paths[2], hw, _digests([*paths, *([hw] if hw else [])]))

    def check_unchanged(self) -> None:
        """Refuse files whose content is not the one digested (changed since the study started).

        Raises
        ------
        DataValidationError
            Naming each changed or unreadable file.
        """
        paths = [self.load, self.pv, self.prices, *([self.hot_water] if self.hot_water else [])]
        now = _digests(paths)
        changed = [p for p, a, b in zip(paths, now, self.sha256, strict=False) if a != b]
        if changed:
            raise DataValidationError(
                [DataIssue(p, "", "changed since the study started (its SHA-256 differs)") for p in changed]
            )

    def to_text(self) -> str:
        """Compact JSON (a task field: the cache key covers the digests)."""
        return json.dumps(
            {
                "load": self.load,
                "pv": self.pv,
                "prices": self.prices,
                "hot_water": self.hot_water,
                "sha256": list(self.sha256),
            },
            sort_keys=True,
            separators=(",", ":"),
        )

    @classmethod
    def from_text(cls, text: str) -> UserFiles:
        """Inverse of :meth:`to_text`."""
        d = json.loads(text)
        return cls(d["load"], d["pv"], d["prices"], d.get("hot_water"), tuple(d.get("sha256", ())))

    @classmethod
    def from_description(cls, d: dict) -> UserFiles:
        """Inverse of :meth:`describe` (a results file's ``settings.user_files``)."""
        keys = [k for k in ("load", "pv", "prices", "hot_water") if k in d]
        return cls(
            d["load"]["path"],
            d["pv"]["path"],
            d["prices"]["path"],
            d["hot_water"]["path"] if "hot_water" in d else None,
            tuple(d[k]["sha256"] for k in keys),
        )

    def describe(self) -> dict[str, dict[str, str]]:
        """What was read, for a report: the file names and their digests."""
        names = {"load": self.load, "pv": self.pv, "prices": self.prices}
        if self.hot_water:
            names["hot_water"] = self.hot_water
        return {k: {"path": v, "sha256": d} for (k, v), d in zip(names.items(), self.sha256, strict=False)}


def year_on_feeder(
    feeder: Feeder | None,
    *,
    seed: int = 0,
    pv_minute_model: str = "wvm",
    files: UserFiles | None = None,
    min_days: int = 1,
) -> ReferenceYear:
    """The year a study of ``feeder`` runs on.

    Parameters
    ----------
    feeder : the feeder simulated; ``None``: the reference feeder (with the embedded year unchanged).
    seed : seed of the minute disaggregation [-].
    pv_minute_model : how PV becomes per-bus minutes (``docs/data.md``).
    files : the user's own files; ``None``: the embedded year, mapped onto the feeder's households
        (:func:`plant_sim.inputs.reference_data.load_reference_year`).
    min_days : days the user's files must span (:data:`YEAR_DAYS` for a hosting-capacity study) [-].

    Raises
    ------
    plant_sim.errors.DataValidationError
        A user file's problems, each naming the file and column.
    """
    from plant_sim.grid.feeder_geometry import rooftop_positions_m
    from plant_sim.inputs.reference_data import load_reference_year, site_key

    if files is None:
        if feeder is None:
            return load_reference_year(seed=seed, pv_minute_model=pv_minute_model)
        hh = tuple(int(h) for h in feeder.households)
        return _mapped_year(int(seed), pv_minute_model, site_key(rooftop_positions_m(feeder)), hh)
    if feeder is None:
        from plant_sim.grid.feeder_io import load_reference_feeder

        feeder = load_reference_feeder()
    hh = tuple(int(h) for h in feeder.households)
    year = _user_year(files, hh, site_key(rooftop_positions_m(feeder)), int(seed), pv_minute_model)
    if min_days > 1:
        from plant_sim.inputs.data_io import check_coverage

        check_coverage(year.params["file_spans"], min_days)
    return year


Sites = tuple[tuple[tuple[float, float], ...], ...]


@lru_cache(maxsize=2)  # a year of a few hundred buses is a few GB; a study asks for it several times
def _mapped_year(seed: int, pv_minute_model: str, sites: Sites, households: tuple[int, ...]) -> ReferenceYear:
    import numpy as np

    from plant_sim.inputs.reference_data import load_reference_year

    return _kept(
        ("embedded", seed, pv_minute_model, sites, households),
        lambda: load_reference_year(
            seed=seed,
            pv_minute_model=pv_minute_model,
            site_positions_m=[np.asarray(b, dtype=float) for b in sites],
            households_per_bus=households,
        ),
    )


@lru_cache(maxsize=2)
def _user_year(
    files: UserFiles, households: tuple[int, ...], sites: Sites, seed: int, pv_minute_model: str
) -> ReferenceYear:
    import numpy as np

    from plant_sim.inputs.reference_data import load_user_year

    files.check_unchanged()
    return _kept(
        ("user", files.to_text(), households, sites, seed, pv_minute_model),
        lambda: load_user_year(
            files.load,
            files.pv,
            files.prices,
            files.hot_water,
            households_per_bus=households[0] if len(set(households)) == 1 else list(households),
            pv_minute_model=pv_minute_model,
            site_positions_m=[np.asarray(b, dtype=float) for b in sites],
            seed=seed,
        ),
    )


def _kept(key: tuple, build: Callable[[], ReferenceYear]) -> ReferenceYear:
    """``build()``, or the year kept under ``key`` in the :data:`YEAR_CACHE_ENV` directory (written there
    after building; a file that cannot be read is built again). Loaded arrays are read-only, as built."""
    import numpy as np

    folder = os.environ.get(YEAR_CACHE_ENV)
    if not folder:
        return build()
    name = hashlib.sha256(json.dumps(key, separators=(",", ":")).encode()).hexdigest()[:32]
    path = Path(folder) / f"{name}.pickle"
    if path.is_file():
        try:
            with path.open("rb") as f:
                year = pickle.load(f)
            for value in vars(year).values():
                if isinstance(value, np.ndarray):
                    value.setflags(write=False)
            return year
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError):
            pass
    year = build()
    tmp = path.with_name(f"{name}.{os.getpid()}.tmp")
    try:  # a folder that cannot take the year (full, gone) only costs the other processes a build
        path.parent.mkdir(parents=True, exist_ok=True)
        with tmp.open("wb") as f:
            pickle.dump(year, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
    return year
