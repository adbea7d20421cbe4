"""A SimBench low-voltage grid with its own annual profiles, as a pandapower net and the user-file format.

SimBench (``simbench`` package, https://simbench.de) publishes benchmark grids with a year of
15-minute profiles per load and generator. :func:`write_simbench_case` writes such a grid in the form any
DSO's own study takes: the pandapower net (``CODE.json``) and the load, PV and price files of
``docs/data.md``, so ``pvdr hosting-capacity`` runs it through the same import and readers.

Mapping (``docs/data.md`` "SimBench grids"):

- Each load element's active and reactive profile (``simbench.get_absolute_values``) is summed per bus, in
  the feeder's column order, at 15 minutes; the reader disaggregates it to minutes.
- The PV file is the feeder's PV per kWp: the sum of the generators' profiles over the sum of their
  ``sn_mva``; each bus's share of the PV is its generators' (the import's ``pv_share``).
- SimBench has no prices: the embedded 2015 day-ahead prices are used on the same month and day
  (29 February takes the 28th's).
- SimBench profile times are German wall-clock time (CET/CEST: the hour of 27 March 2016 02:00 is
  skipped, that of 30 October 02:00 repeated); they are written with their offsets, and the reader puts
  them on local standard time (UTC+01:00), where the 366 x 96 rows are a gapless year.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from plant_sim.errors import PlantSimError

#: Time zone of SimBench's profile times (wall clock with daylight saving).
SIMBENCH_TIME_ZONE = "Europe/Berlin"
#: Offset of the local standard time the prices are written in from UTC [min].
SIMBENCH_UTC_OFFSET_MIN = 60


class SimbenchError(PlantSimError):
    """A SimBench code that is unknown or not a low-voltage grid, or the package is missing."""


@dataclass(frozen=True)
class SimbenchCase:
    """Where :func:`write_simbench_case` wrote a grid.

    Attributes
    ----------
    code : the SimBench code.
    network : the pandapower net (``pandapower.to_json``).
    load, pv, prices : the user files (``docs/data.md``).
    n_loads, n_sgens : load and generator elements of the grid [-].
    """

    code: str
    network: Path
    load: Path
    pv: Path
    prices: Path
    n_loads: int
    n_sgens: int


def low_voltage_codes() -> list[str]:
    """The SimBench codes of the low-voltage grids with their switches (``1-LV-*--0-sw``)."""
    sb = _simbench()
    return [c for c in sb.collect_all_simbench_codes() if c.startswith("1-LV-") and c.endswith("--0-sw")]


def _simbench() -> Any:
    try:
        import simbench
    except ImportError:  # pragma: no cover - the dev environment has it
        raise SimbenchError("--simbench needs the simbench package: pip install 'pvdr[simbench]'") from None
    return simbench


def simbench_net(code: str) -> Any:
    """The SimBench grid ``code`` with its profiles (a pandapower net).

    Raises
    ------
    SimbenchError
        An unknown code (the message lists the low-voltage ones).
    """
    sb = _simbench()
    if code not in set(sb.collect_all_simbench_codes()):
        raise SimbenchError(
            f"unknown SimBench code {code!r}; low-voltage grids: {', '.join(low_voltage_codes())}"
        )
    return sb.get_simbench_net(code)


def _times_rfc3339(times: Any) -> np.ndarray:
    """SimBench ``dd.mm.yyyy HH:MM`` wall-clock strings as RFC 3339 with their CET/CEST offsets (the
    repeated autumn hour is told apart by its order)."""
    import pandas as pd

    t = pd.to_datetime(pd.Series(times), format="%d.%m.%Y %H:%M")
    t = t.dt.tz_localize(SIMBENCH_TIME_ZONE, ambiguous="infer", nonexistent="raise")
    return np.array([x.isoformat() for x in t])


def _prices_on(days: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The embedded 2015 hourly prices on ``days`` by month and day: hour starts and prices [EUR/MWh]."""
    from plant_sim.inputs.year import embedded_prices

    day0, price = embedded_prices()
    by_date = {str(d)[5:]: k for k, d in enumerate(day0.astype("datetime64[D]"))}
    rows = []
    for d in days.astype("datetime64[D]"):
        md = str(d)[5:]
        rows.append(by_date["02-28" if md == "02-29" else md])
    hours = (days.astype("datetime64[m]")[:, None] + (np.arange(24) * 60).astype("timedelta64[m]")).ravel()
    return hours, price.reshape(-1, 24)[rows].ravel()


def write_simbench_case(code: str, directory: str | Path) -> SimbenchCase:
    """Write SimBench grid ``code`` and its year as a pandapower net and user files in ``directory``.

    Parameters
    ----------
    code : a SimBench code, e.g. ``1-LV-rural3--0-sw`` (:func:`low_voltage_codes`).
    directory : created if missing; ``CODE.json`` (the net), ``load.parquet``, ``pv.parquet``, ``prices.csv``.

    Returns
    -------
    SimbenchCase

    Raises
    ------
    SimbenchError
        Unknown code, a grid without load or PV profiles, or no simbench package.
    plant_sim.grid.feeder.FeederValidationError
        A grid the feeder import refuses (naming the element).
    """
    import pandapower
    import pandas as pd

    from plant_sim.grid.feeder_io import from_pandapower

    sb = _simbench()
    net = simbench_net(code)
    feeder = from_pandapower(net, name=code)  # refuses what pvdr cannot simulate, before any file is written
    prof = sb.get_absolute_values(net, profiles_instead_of_study_cases=True)
    p_load, q_load, p_sgen = prof[("load", "p_mw")], prof[("load", "q_mvar")], prof[("sgen", "p_mw")]
    if p_load.shape[1] == 0 or p_sgen.shape[1] == 0:
        raise SimbenchError(f"SimBench grid {code}: no load or no PV profiles")
    times = _times_rfc3339(net.profiles["load"]["time"])
    col = {int(b): j for j, b in enumerate(feeder.load_bus_ids)}
    n = len(times)
    p_bus_kw = np.zeros((n, len(col)))
    q_bus_kvar = np.zeros((n, len(col)))
    loads = net.load.loc[p_load.columns]
    in_service = loads["in_service"].astype(bool).to_numpy()
    for k, (idx, b) in enumerate(loads["bus"].astype(int).items()):
        if not in_service[k]:
            continue
        if int(b) not in col:
            raise SimbenchError(
                f"SimBench grid {code}: load {idx} at bus {b}, which is not a load bus of the feeder"
            )
        p_bus_kw[:, col[int(b)]] += p_load.iloc[:, k].to_numpy() * 1e3
        q_bus_kvar[:, col[int(b)]] += q_load.iloc[:, k].to_numpy() * 1e3
    sgens = net.sgen.loc[p_sgen.columns]
    on = sgens["in_service"].astype(bool).to_numpy()
    kwp = float(sgens["sn_mva"].to_numpy()[on].sum()) * 1e3
    pv_kw_per_kwp = np.clip(p_sgen.to_numpy()[:, on].sum(axis=1) * 1e3 / kwp, 0.0, None)

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    network = d / f"{code}.json"
    pandapower.to_json(net, str(network))
    load_df = {"timestamp": times}
    for j in range(len(col)):
        load_df[f"bus_{j + 1}_p_kw"] = p_bus_kw[:, j]
    for j in range(len(col)):
        load_df[f"bus_{j + 1}_q_kvar"] = q_bus_kvar[:, j]
    load_path, pv_path, price_path = d / "load.parquet", d / "pv.parquet", d / "prices.csv"
    pd.DataFrame(load_df).to_parquet(load_path, index=False)
    pd.DataFrame({"timestamp": times, "pv_p_kw_per_kwp": pv_kw_per_kwp}).to_parquet(pv_path, index=False)
    first = np.datetime64(str(times[0])[:10], "D")  # midnight of 1 January is standard time
    days = first + np.arange(n // 96)
    hours, price_eur_per_mwh = _prices_on(days)
    h, m = divmod(SIMBENCH_UTC_OFFSET_MIN, 60)
    stamps = np.char.add(hours.astype("datetime64[s]").astype(str), f"+{h:02d}:{m:02d}")
    pd.DataFrame({"timestamp": stamps, "price_eur_per_mwh": price_eur_per_mwh}).to_csv(
        price_path, index=False
    )
    return SimbenchCase(code, network, load_path, pv_path, price_path, int(in_service.sum()), int(on.sum()))
