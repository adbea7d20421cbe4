"""Reading and writing feeders: the JSON feeder file and pandapower nets.

The feeder file (``format: "pvdr-feeder"``, ``version: 1``; documented in ``docs/feeder.md``)::

    {
      "format": "pvdr-feeder", "version": 1, "name": "my feeder",
      "u_rated_v": 400, "f_hz": 50,
      "slack": {"bus": 0, "v_pu": 1.01},
      "buses": [
        {"id": 0, "name": "busbar"},
        {"id": 1, "households": 10, "has_ewh": true, "pv_share": 0.5},
        {"id": 2, "households": 10, "has_ewh": true, "pv_share": 0.5}
      ],
      "lines": [
        {"id": 1, "from_bus": 0, "to_bus": 1, "cable_type": "NAYY 4x150 SE", "length_km": 0.2},
        {"id": 2, "from_bus": 1, "to_bus": 2, "r_ohm_per_km": 0.32, "x_ohm_per_km": 0.082,
         "i_max_a": 264, "length_km": 0.05}
      ]
    }

Bus defaults: ``name`` = ``"bus <id>"``, ``u_rated_v`` = the file's, ``households`` = 0, ``has_ewh`` = false,
``pv_share`` = 0 (if no bus gives ``pv_share``, the PV is spread evenly over the buses with households).
A line gives either ``cable_type`` (a name of :data:`plant_sim.grid.cable_types.CABLE_TYPES`) or
``r_ohm_per_km`` and ``x_ohm_per_km`` (then ``c_nf_per_km`` defaults to 0 and ``i_max_a`` is required);
explicit per-km values override the catalogue's. A ``cable_type`` outside the catalogue is a label only and
needs ``r_ohm_per_km``, ``x_ohm_per_km`` and ``i_max_a`` (e.g. pandapower's std_type names).

Every problem in a file is collected and raised once as :class:`~plant_sim.errors.FeederValidationError`.
pandapower is imported only inside :func:`to_pandapower` and :func:`from_pandapower` (test dependency).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from plant_sim.errors import FeederIssue, FeederValidationError
from plant_sim.grid.cable_types import CABLE_TYPES
from plant_sim.grid.feeder import DEFAULT_V_SLACK_PU, Feeder, empty_buses, empty_lines, validate_feeder

FORMAT_NAME = "pvdr-feeder"
FORMAT_VERSION = 1
REFERENCE_FEEDER = "reference"


def feeder_from_dict(data: dict[str, Any], source: str = "feeder") -> Feeder:
    """Build a :class:`Feeder` from the parsed feeder file.

    Parameters
    ----------
    data : dict
        Parsed JSON of the feeder file.
    source : str
        Name used in error messages (e.g. the file name).

    Returns
    -------
    Feeder

    Raises
    ------
    FeederValidationError
        With every problem found (file structure, cable types, and :func:`validate_feeder`).
    """
    issues: list[FeederIssue] = []
    if not isinstance(data, dict):
        raise FeederValidationError([FeederIssue(source, "top level must be a JSON object")])
    if data.get("format", FORMAT_NAME) != FORMAT_NAME:
        issues.append(FeederIssue(source, f"format must be {FORMAT_NAME!r}, got {data.get('format')!r}"))
    if int(data.get("version", FORMAT_VERSION)) != FORMAT_VERSION:
        issues.append(FeederIssue(source, f"unsupported version {data.get('version')!r}"))
    u_rated_v = float(data.get("u_rated_v", 400.0))
    slack = data.get("slack")
    slack_bus: int | None = None
    v_slack_pu = DEFAULT_V_SLACK_PU
    if isinstance(slack, dict) and "bus" in slack:
        slack_bus = int(slack["bus"])
        v_slack_pu = float(slack.get("v_pu", DEFAULT_V_SLACK_PU))
    raw_buses = data.get("buses")
    raw_lines = data.get("lines")
    if not isinstance(raw_buses, list):
        issues.append(FeederIssue(source, "'buses' must be a list"))
        raw_buses = []
    if not isinstance(raw_lines, list):
        issues.append(FeederIssue(source, "'lines' must be a list"))
        raw_lines = []

    bus = empty_buses(len(raw_buses))
    for k, rb in enumerate(raw_buses):
        if not isinstance(rb, dict) or "id" not in rb:
            issues.append(FeederIssue(f"buses[{k}]", "each bus needs an 'id'"))
            bus["id"][k] = -1 - k
            continue
        bus["id"][k] = int(rb["id"])
        bus["name"][k] = str(rb.get("name", f"bus {rb['id']}"))
        bus["u_rated_v"][k] = float(rb.get("u_rated_v", u_rated_v))
        bus["households"][k] = int(rb.get("households", 0))
        bus["has_ewh"][k] = bool(rb.get("has_ewh", False))
        bus["pv_share"][k] = float(rb.get("pv_share", 0.0))
    if bus.size and not any(isinstance(rb, dict) and "pv_share" in rb for rb in raw_buses):
        with_households = bus["households"] > 0
        if with_households.any():
            bus["pv_share"][with_households] = 1.0 / with_households.sum()

    line = empty_lines(len(raw_lines))
    for k, rl in enumerate(raw_lines):
        label = f"line {rl.get('id', f'[{k}]')}" if isinstance(rl, dict) else f"lines[{k}]"
        if not isinstance(rl, dict):
            issues.append(FeederIssue(label, "each line must be an object"))
            continue
        missing = [key for key in ("id", "from_bus", "to_bus", "length_km") if key not in rl]
        if missing:
            issues.append(FeederIssue(label, f"missing {', '.join(missing)}"))
        line["id"][k] = int(rl.get("id", -1 - k))
        line["from_bus"][k] = int(rl.get("from_bus", -1))
        line["to_bus"][k] = int(rl.get("to_bus", -1))
        length_km = float(rl.get("length_km", 0.0))
        line["length_km"][k] = length_km
        cable_name = rl.get("cable_type")
        r_km = rl.get("r_ohm_per_km")
        x_km = rl.get("x_ohm_per_km")
        c_km = rl.get("c_nf_per_km")
        i_max = rl.get("i_max_a")
        if cable_name is not None:
            cable = CABLE_TYPES.get(str(cable_name))
            if cable is None and not (r_km is None or x_km is None or i_max is None):
                pass  # a name outside the catalogue labels a line whose values are all given
            elif cable is None:
                issues.append(
                    FeederIssue(
                        label, f"unknown cable type {cable_name!r} (known: {', '.join(sorted(CABLE_TYPES))})"
                    )
                )
            else:
                r_km = cable.r_ohm_per_km if r_km is None else r_km
                x_km = cable.x_ohm_per_km if x_km is None else x_km
                c_km = cable.c_nf_per_km if c_km is None else c_km
                i_max = cable.i_max_a if i_max is None else i_max
            line["cable_type"][k] = str(cable_name)
        elif r_km is None or x_km is None:
            issues.append(
                FeederIssue(label, "needs a 'cable_type' or both 'r_ohm_per_km' and 'x_ohm_per_km'")
            )
        if cable_name is None and i_max is None:
            issues.append(FeederIssue(label, "needs 'i_max_a' when no 'cable_type' is given"))
        line["r_ohm"][k] = float(r_km if r_km is not None else np.nan) * length_km
        line["x_ohm"][k] = float(x_km if x_km is not None else np.nan) * length_km
        line["c_nf"][k] = float(c_km if c_km is not None else 0.0) * length_km
        line["i_max_a"][k] = float(i_max if i_max is not None else np.nan)

    # Structural validation; lines whose impedance is unknown because of an issue above are not re-reported.
    unknown_r = ~np.isfinite(line["r_ohm"]) | ~np.isfinite(line["x_ohm"])
    checked = line.copy()
    checked["r_ohm"][unknown_r] = 1.0
    checked["x_ohm"][unknown_r] = 1.0
    checked["i_max_a"][~np.isfinite(checked["i_max_a"])] = 1.0
    issues += validate_feeder(bus, checked, slack_bus, v_slack_pu)
    if issues:
        raise FeederValidationError(issues)
    return Feeder(
        name=str(data.get("name", source)),
        bus=bus,
        line=line,
        slack_bus=int(slack_bus),  # type: ignore[arg-type]
        v_slack_pu=v_slack_pu,
        f_hz=float(data.get("f_hz", 50.0)),
        meta=dict(data.get("meta", {})),
    )


def feeder_to_dict(feeder: Feeder) -> dict[str, Any]:
    """Return the feeder-file representation of ``feeder`` (inverse of :func:`feeder_from_dict`).

    Lines with a catalogue cable type whose per-km values match the catalogue are written by name and
    length; all others with explicit per-km values.
    """
    buses = [
        {
            "id": int(b["id"]),
            "name": str(b["name"]),
            "households": int(b["households"]),
            "has_ewh": bool(b["has_ewh"]),
            "pv_share": float(b["pv_share"]),
        }
        for b in feeder.bus
    ]
    lines = []
    for ln in feeder.line:
        length_km = float(ln["length_km"])
        entry: dict[str, Any] = {
            "id": int(ln["id"]),
            "from_bus": int(ln["from_bus"]),
            "to_bus": int(ln["to_bus"]),
        }
        per_km = {
            "r_ohm_per_km": float(ln["r_ohm"]) / length_km,
            "x_ohm_per_km": float(ln["x_ohm"]) / length_km,
            "c_nf_per_km": float(ln["c_nf"]) / length_km,
            "i_max_a": float(ln["i_max_a"]),
        }
        cable = CABLE_TYPES.get(str(ln["cable_type"]))
        if cable is not None and all(
            np.isclose(per_km[key], getattr(cable, key), rtol=1e-9, atol=1e-12) for key in per_km
        ):
            entry["cable_type"] = cable.name
        else:
            if ln["cable_type"]:
                entry["cable_type"] = str(ln["cable_type"])
            entry.update(per_km)
        entry["length_km"] = round(length_km, 12)
        lines.append(entry)
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "name": feeder.name,
        "u_rated_v": feeder.u_rated_v,
        "f_hz": feeder.f_hz,
        "slack": {"bus": int(feeder.slack_bus), "v_pu": float(feeder.v_slack_pu)},
        "buses": buses,
        "lines": lines,
        "meta": feeder.meta,
    }


def read_feeder(path: str | Path) -> Feeder:
    """Read and validate a feeder file (JSON, format above).

    Parameters
    ----------
    path : str or pathlib.Path
        File name.

    Raises
    ------
    FeederValidationError
        If the file is not valid JSON or describes an invalid feeder (all problems at once).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FeederValidationError([FeederIssue(str(path), f"not valid JSON: {exc}")]) from exc
    return feeder_from_dict(data, source=str(path))


def read_network(path: str | Path) -> Feeder:
    """Read a feeder from a feeder file or from a pandapower net saved as JSON (``pandapower.to_json``).

    A JSON object with ``"format": "pvdr-feeder"`` or a ``"buses"`` list is a feeder file
    (:func:`read_feeder`); one that pandapower wrote (``"_module"``/``"_object"`` keys) is imported by
    :func:`from_pandapower`, named after the file.

    Raises
    ------
    FeederValidationError
        The file is missing, not JSON, neither kind, or describes an invalid feeder (every problem at once).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FeederValidationError([FeederIssue(str(path), "no such file")]) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FeederValidationError([FeederIssue(str(path), f"not valid JSON: {exc}")]) from exc
    if isinstance(data, dict) and (data.get("format") == FORMAT_NAME or "buses" in data):
        return feeder_from_dict(data, source=str(path))
    if isinstance(data, dict) and "_module" in data and "_object" in data:
        import pandapower as pp

        try:
            net = pp.from_json(str(path))
        except Exception as exc:  # pandapower raises many kinds on a damaged file
            raise FeederValidationError(
                [FeederIssue(str(path), f"not a readable pandapower net: {exc}")]
            ) from exc
        return from_pandapower(net, name=path.stem)
    raise FeederValidationError(
        [FeederIssue(str(path), f"neither a {FORMAT_NAME} file nor a pandapower net saved as JSON")]
    )


def write_feeder(feeder: Feeder, path: str | Path) -> None:
    """Write ``feeder`` as a feeder file (JSON, indented)."""
    Path(path).write_text(json.dumps(feeder_to_dict(feeder), indent=2) + "\n", encoding="utf-8")


def load_reference_feeder(name: str = REFERENCE_FEEDER) -> Feeder:
    """Load a feeder shipped with the package (``plant_sim/data/feeders/<name>.json``).

    The default is the calibrated 20-bus 400 V suburban double feeder (``docs/feeder.md``).
    """
    text = (
        resources.files("plant_sim").joinpath("data", "feeders", f"{name}.json").read_text(encoding="utf-8")
    )
    return feeder_from_dict(json.loads(text), source=f"{name}.json")


# --- pandapower ------------------------------------------------------------------------------------------


def to_pandapower(feeder: Feeder, p_kw: np.ndarray | None = None, q_kvar: np.ndarray | None = None) -> Any:
    """Export ``feeder`` to a pandapower net (one ``ext_grid`` at the slack, one load per injection bus).

    Parameters
    ----------
    feeder : Feeder
    p_kw : numpy.ndarray, optional
        Active load per injection bus [kW], shape (n_load_bus,); PV feed-in is negative load. Default 0.
    q_kvar : numpy.ndarray, optional
        Reactive load per injection bus [kvar], shape (n_load_bus,). Default 0.

    Returns
    -------
    pandapower.pandapowerNet
        Buses carry the extra columns ``pvdr_id``, ``households``, ``has_ewh``, ``pv_share``; lines carry
        ``pvdr_id`` and the cable type in ``std_type``-free column ``cable_type``; loads ``pvdr_bus``.
    """
    import pandapower as pp

    n_load = feeder.n_load_bus
    p = np.zeros(n_load) if p_kw is None else np.asarray(p_kw, dtype=float)
    q = np.zeros(n_load) if q_kvar is None else np.asarray(q_kvar, dtype=float)
    net = pp.create_empty_network(name=feeder.name, f_hz=feeder.f_hz)
    index: dict[int, int] = {}
    for b in feeder.bus:
        index[int(b["id"])] = pp.create_bus(net, vn_kv=float(b["u_rated_v"]) / 1e3, name=str(b["name"]))
    net.bus["pvdr_id"] = feeder.bus["id"]
    net.bus["households"] = feeder.bus["households"]
    net.bus["has_ewh"] = feeder.bus["has_ewh"]
    net.bus["pv_share"] = feeder.bus["pv_share"]
    pp.create_ext_grid(
        net, bus=index[feeder.slack_bus], vm_pu=feeder.v_slack_pu, va_degree=0.0, name="busbar"
    )
    for ln in feeder.line:
        length_km = float(ln["length_km"])
        pp.create_line_from_parameters(
            net,
            from_bus=index[int(ln["from_bus"])],
            to_bus=index[int(ln["to_bus"])],
            length_km=length_km,
            r_ohm_per_km=float(ln["r_ohm"]) / length_km,
            x_ohm_per_km=float(ln["x_ohm"]) / length_km,
            c_nf_per_km=float(ln["c_nf"]) / length_km,
            max_i_ka=float(ln["i_max_a"]) / 1e3,
            name=str(ln["cable_type"]) or f"line {ln['id']}",
        )
    net.line["pvdr_id"] = feeder.line["id"]
    net.line["cable_type"] = feeder.line["cable_type"]
    for j, bus_id in enumerate(feeder.load_bus_ids.tolist()):
        pp.create_load(net, bus=index[bus_id], p_mw=p[j] / 1e3, q_mvar=q[j] / 1e3, name=f"load {bus_id}")
    net.load["pvdr_bus"] = feeder.load_bus_ids
    return net


def _cut_at_transformer(net: Any, ext: Any, issues: list[FeederIssue]) -> tuple[Any, int | None, dict]:
    """The buses of ``net`` below its one MV/LV transformer, the slack there, and the transformer's data.

    A net whose ``ext_grid`` feeds the high-voltage side of exactly one in-service two-winding transformer
    is cut at the transformer's low-voltage bus: that bus becomes the slack (held at the ``ext_grid``'s
    ``vm_pu``), the buses on the high-voltage side are dropped. The transformer's rating is kept
    (``meta["transformer"]``: ``sn_kva``, ``vk_percent``, ``vkr_percent``, the buses). Without an in-service
    transformer the net is returned as it is.
    """
    buses = net.bus[net.bus["in_service"].astype(bool)]
    if "trafo" not in net or not len(net.trafo):
        return buses, None, {}
    trafo = net.trafo[net.trafo["in_service"].astype(bool)]
    if len(trafo) == 0:
        return buses, None, {}
    if len(trafo) > 1:
        issues.append(FeederIssue("trafo", f"one MV/LV transformer supported, got {len(trafo)} in service"))
        return buses, None, {}
    tr = trafo.iloc[0]
    hv, lv = int(tr["hv_bus"]), int(tr["lv_bus"])
    if len(ext) == 1 and int(ext["bus"].iloc[0]) != hv:
        issues.append(FeederIssue("trafo", f"the ext_grid must feed the transformer's high-voltage bus {hv}"))
        return buses, None, {}
    lv_kv = float(net.bus.at[lv, "vn_kv"])
    keep = buses["vn_kv"].to_numpy(dtype=float) == lv_kv
    meta = {
        "transformer": {
            "name": str(tr.get("name") or f"trafo {trafo.index[0]}"),
            "sn_kva": float(tr["sn_mva"]) * 1e3,
            "vk_percent": float(tr["vk_percent"]),
            "vkr_percent": float(tr["vkr_percent"]),
            "hv_bus": hv,
            "lv_bus": lv,
            "modelled": False,
        }
    }
    return buses[keep], lv, meta


def _open_lines(net: Any, issues: list[FeederIssue]) -> set[int]:
    """Indices of the lines an open switch disconnects; what the import cannot read goes to ``issues``."""
    out: set[int] = set()
    if "switch" not in net or not len(net.switch):
        return out
    for idx, sw in net.switch.iterrows():
        closed = bool(sw["closed"])
        et = str(sw["et"])
        if et == "l":
            if not closed:
                out.add(int(sw["element"]))
        elif et == "t":
            if not closed:
                issues.append(
                    FeederIssue(f"switch {idx}", "open transformer switch: the feeder has no supply")
                )
        elif et == "b":
            if closed:
                issues.append(
                    FeederIssue(
                        f"switch {idx}",
                        "closed bus-bus switches are not supported; merge the two buses first",
                    )
                )
        else:
            issues.append(FeederIssue(f"switch {idx}", f"switches at {et!r} elements are not supported"))
    return out


def _households_from_loads(net: Any, bus_index: Any, issues: list[FeederIssue] | None = None) -> np.ndarray:
    """Households per bus of ``bus_index`` (pandapower indices): one per in-service ``load`` element, or its
    ``households`` column where the load table has one. An in-service load at a bus outside ``bus_index``
    (unknown, out of service, or on the transformer's high-voltage side) goes to ``issues``."""
    out = np.zeros(len(bus_index), dtype=np.int32)
    if "load" not in net or not len(net.load):
        return out
    loads = net.load[net.load["in_service"].astype(bool)]
    if issues is not None:
        known = set(int(b) for b in bus_index)
        for idx, b in loads["bus"].items():
            if int(b) not in known:
                where = (
                    "an unknown bus" if int(b) not in set(net.bus.index) else "a bus outside the LV feeder"
                )
                issues.append(FeederIssue(f"load {idx}", f"at {where} ({int(b)}): it cannot be simulated"))
    per_load = loads["households"] if "households" in loads else 1
    count = (loads.assign(_hh=per_load)).groupby("bus")["_hh"].sum()
    pos = {int(b): k for k, b in enumerate(bus_index)}
    for b, n in count.items():
        if int(b) in pos:
            out[pos[int(b)]] = int(n)
    return out


def from_pandapower(net: Any, name: str | None = None) -> Feeder:
    """Import a radial LV feeder from a pandapower net.

    The net must have exactly one in-service ``ext_grid``: either at the LV busbar (the slack, its ``vm_pu``
    the busbar voltage) or at the high-voltage side of one MV/LV two-winding transformer, which is then cut
    at its LV bus (the slack, at the ``ext_grid``'s ``vm_pu``; the transformer's impedance is not modelled,
    as in the reference feeder, and its rating is kept in ``meta["transformer"]``). In-service lines only
    between buses of one voltage level; no three-winding transformers, impedances or DC lines. Switches at
    lines and transformers are read as they stand: a closed one changes nothing, an open line switch takes
    its line out (a bus it leaves without supply is refused); an open transformer switch and bus-bus
    switches are refused.

    Bus attributes written by :func:`to_pandapower` (``pvdr_id``, ``households``, ``has_ewh``,
    ``pv_share``) are read back if present. Otherwise bus ids are the pandapower indices; households are one
    per in-service ``load`` element at the bus (or the load table's ``households`` column); every bus with
    households has one EWH; the PV is shared over the buses with an ``sgen`` (by its ``p_mw``) or, without
    sgens, over the buses with households in proportion to their households. Out-of-service elements are
    ignored.

    Raises
    ------
    FeederValidationError
        With every problem found.
    """
    issues: list[FeederIssue] = []
    ext = net.ext_grid[net.ext_grid["in_service"].astype(bool)]
    if len(ext) != 1:
        issues.append(FeederIssue("slack", f"need exactly one in-service ext_grid, got {len(ext)}"))
    buses, lv_slack, meta = _cut_at_transformer(net, ext, issues)
    for table in ("trafo3w", "impedance", "dcline"):
        if table in net and len(net[table]) and net[table]["in_service"].astype(bool).any():
            issues.append(FeederIssue(table, f"{table} elements are not supported"))
    lines_open = _open_lines(net, issues)

    pp_to_id = {
        int(i): int(v)
        for i, v in zip(buses.index, buses["pvdr_id"] if "pvdr_id" in buses else buses.index, strict=True)
    }
    bus = empty_buses(len(buses))
    bus["id"] = [pp_to_id[int(i)] for i in buses.index]
    bus["name"] = [
        str(n) if isinstance(n, str) and n else f"bus {pp_to_id[int(i)]}" for i, n in buses["name"].items()
    ]
    bus["u_rated_v"] = buses["vn_kv"].to_numpy(dtype=float) * 1e3
    if "households" in buses:
        bus["households"] = buses["households"].to_numpy(dtype=np.int32)
    else:
        bus["households"] = _households_from_loads(net, buses.index, issues)
    if "has_ewh" in buses:
        bus["has_ewh"] = buses["has_ewh"].to_numpy(dtype=bool)
    else:
        bus["has_ewh"] = bus["households"] > 0
    sgen = net.sgen[net.sgen["in_service"].astype(bool)] if "sgen" in net and len(net.sgen) else None
    if "pv_share" in buses:
        bus["pv_share"] = buses["pv_share"].to_numpy(dtype=float)
    elif sgen is not None and sgen["p_mw"].sum() > 0:
        kwp = sgen[sgen["bus"].isin(buses.index)].groupby("bus")["p_mw"].sum()
        rows = np.searchsorted(buses.index.to_numpy(), kwp.index.to_numpy())
        bus["pv_share"][rows] = kwp.to_numpy() / kwp.sum()
    elif bus["households"].sum() > 0:
        bus["pv_share"] = bus["households"] / bus["households"].sum()

    lines = net.line[net.line["in_service"].astype(bool) & ~net.line.index.isin(lines_open)]
    if lv_slack is not None:  # lines wholly on the high-voltage side go with its buses
        kept = lines["from_bus"].isin(buses.index) | lines["to_bus"].isin(buses.index)
        lines = lines[kept]
    line = empty_lines(len(lines))
    line["id"] = lines["pvdr_id"].to_numpy() if "pvdr_id" in lines else lines.index.to_numpy()
    for k, (idx, ln) in enumerate(lines.iterrows()):
        for end, col in (("from_bus", "from_bus"), ("to_bus", "to_bus")):
            pp_bus = int(ln[col])
            if pp_bus not in pp_to_id:
                issues.append(FeederIssue(f"line {idx}", f"{end} {pp_bus} is not an in-service bus"))
                line[end][k] = -1
            else:
                line[end][k] = pp_to_id[pp_bus]
        parallel = float(ln.get("parallel", 1) or 1)
        length_km = float(ln["length_km"])
        line["length_km"][k] = length_km
        line["r_ohm"][k] = float(ln["r_ohm_per_km"]) * length_km / parallel
        line["x_ohm"][k] = float(ln["x_ohm_per_km"]) * length_km / parallel
        line["c_nf"][k] = float(ln["c_nf_per_km"]) * length_km * parallel
        line["i_max_a"][k] = float(ln["max_i_ka"]) * 1e3 * parallel
        cable = ln["cable_type"] if "cable_type" in lines else ln.get("std_type")
        line["cable_type"][k] = cable if isinstance(cable, str) else ""
    slack_pp = lv_slack if lv_slack is not None else (int(ext["bus"].iloc[0]) if len(ext) == 1 else None)
    slack_bus = pp_to_id.get(slack_pp) if slack_pp is not None else None
    v_slack_pu = float(ext["vm_pu"].iloc[0]) if len(ext) == 1 else DEFAULT_V_SLACK_PU
    if len(ext) == 1 and slack_bus is None:
        issues.append(FeederIssue("slack", "ext_grid bus is not an in-service bus"))
    issues += validate_feeder(bus, line, slack_bus, v_slack_pu)
    if issues:
        raise FeederValidationError(issues)
    return Feeder(
        name=name if name is not None else (str(net.name) if getattr(net, "name", "") else "pandapower net"),
        bus=bus,
        line=line,
        slack_bus=int(slack_bus),  # type: ignore[arg-type]
        v_slack_pu=v_slack_pu,
        f_hz=float(getattr(net, "f_hz", 50.0)),
        meta=meta,
    )
