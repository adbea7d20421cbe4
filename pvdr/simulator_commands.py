"""The simulator's commands of ``pvdr`` (``feeder-report``, ``simulate``, ``demo``, ``reproduce``): the edge
where files, terminals and processes meet the plant simulator. Needs the ``sim`` extra; ``reproduce`` with
the Dask engine the ``reproduce`` extra. :func:`register` adds them to the root app of :mod:`pvdr.cli`."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, cast

import typer

from plant_sim.errors import PlantSimError
from plant_sim.forecast.scenarios import N_SCENARIOS_DEFAULT
from plant_sim.grid.feeder import REFERENCE_P_MAX_KW
from plant_sim.inputs.pv_minute import DEFAULT_PV_MINUTE_MODEL
from plant_sim.studies.backflow_limit import REFERENCE_P_MIN_KW

commands = typer.Typer()


def _fail(message: str, code: int = 2) -> typer.Exit:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    return typer.Exit(code)


def _say(message: str) -> None:
    typer.echo(f"... {message}", err=True)


#: The own-data options shared by ``simulate``, ``reproduce``, ``hosting-capacity`` and ``feeder-report``.
LoadOption = Annotated[
    Path | None,
    typer.Option("--load", help="Own passive load per bus (CSV/Parquet, 1 to 60 min; docs/data.md)."),
]
PvOption = Annotated[Path | None, typer.Option("--pv", help="Own PV per kWp (CSV/Parquet, 1 to 60 min).")]
PricesOption = Annotated[Path | None, typer.Option("--prices", help="Own hourly spot prices (CSV/Parquet).")]
HotWaterOption = Annotated[
    Path | None, typer.Option("--hot-water", help="Own daily hot-water draw profile (CSV/Parquet).")
]
HotWaterSeasonOption = Annotated[
    str,
    typer.Option(
        "--hot-water-season",
        help="Daily hot-water energy over the year: flat (every day the mean) or seasonal (the same "
        "volume heated from the seasonal mains temperature, same annual mean; docs/ewh.md).",
    ),
]


def _check_season(season: str) -> str:
    from plant_sim.devices.ewh import HOT_WATER_SEASONS

    if season not in HOT_WATER_SEASONS:
        raise _fail(f"--hot-water-season: must be one of {', '.join(HOT_WATER_SEASONS)}, got {season!r}")
    return season


def _own_files(load: Path | None, pv: Path | None, prices: Path | None, hot_water: Path | None = None):
    """The user's files as :class:`~plant_sim.inputs.feeder_year.UserFiles`, ``None`` without any.

    Raises
    ------
    typer.Exit
        Code 2: only some of the three given, or a file missing (named).
    """
    from plant_sim.inputs.feeder_year import UserFiles

    own = [load, pv, prices]
    if not any(own) and hot_water is None:
        return None
    if not all(own):
        raise _fail("--load, --pv and --prices go together (your own data replaces all three)")
    try:
        return UserFiles.of(cast(Path, load), cast(Path, pv), cast(Path, prices), hot_water)
    except PlantSimError as exc:
        raise _fail(str(exc)) from None


_PAPER = {
    "pv_capacity_factor": ("9.83 %", lambda v: f"{100 * v:.2f} %"),
    "consumption_kwh_per_household_year": ("~2,607 kWh", lambda v: f"{v:,.0f} kWh"),
    "hot_water_kwh_per_household_day": ("1.03 kWh", lambda v: f"{v:.2f} kWh"),
    "peak_load_kw": ("220 kVA", lambda v: f"{v:.1f} kW"),
    "peak_load_with_ewh_kw": ("220 kVA", lambda v: f"{v:.1f} kW"),
    "design_peak_kw": ("220 kVA", lambda v: f"{v:.1f} kW"),
    "min_voltage_pu_at_peak": (">= 0.96 p.u.", lambda v: f"{v:.4f} p.u."),
    "min_voltage_pu_at_p_max": (">= 0.96 p.u.", lambda v: f"{v:.4f} p.u."),
    "min_voltage_pu_year_no_pv": (">= 0.96 p.u.", lambda v: f"{v:.4f} p.u."),
    "dachcz_hosting_capacity_pct": ("28.57 %", lambda v: f"{v:.2f} %"),
    "dachcz_kwp_per_household": ("0.865 kWp", lambda v: f"{v:.3f} kWp"),
    "losses_pct_at_zero_pv": ("1.81 %", lambda v: f"{v:.2f} %"),
    "p_min_kw": ("(not given)", lambda v: f"{v:.0f} kW"),
}


@commands.command("feeder-report")
def feeder_report(
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    out: Annotated[Path, typer.Option(help="Directory for the topology plot (PNG).")] = Path("out"),
    feeder_file: Annotated[
        Path | None,
        typer.Option(
            "--feeder",
            help="Feeder file (JSON, docs/feeder.md) or pandapower net (pandapower.to_json); "
            "default: the reference.",
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of the minute disaggregation and initial EWH SoC.")] = 0,
    load: LoadOption = None,
    pv: PvOption = None,
    prices: PricesOption = None,
    hot_water: HotWaterOption = None,
    pv_minute_model: Annotated[
        str,
        typer.Option(help="PV at one minute and per bus: wvm, point_sensor or interpolated (docs/data.md)."),
    ] = DEFAULT_PV_MINUTE_MODEL,
    p_min_quantile: Annotated[
        float,
        typer.Option(help="Share of the violating minutes allowed above p_min_kw [-] (0: the safe limit)."),
    ] = 0.0,
) -> None:
    """Calibration of the reference data and feeder, the DACHCZ hosting capacity and the backflow limit."""
    from api.inprocess import direct_client
    from plant_sim.grid.feeder_io import load_reference_feeder, read_network
    from plant_sim.inputs.feeder_year import year_on_feeder
    from plant_sim.inputs.pv_minute import PV_MINUTE_MODELS
    from plant_sim.loop.no_dr_schedule import no_dr_schedule
    from plant_sim.studies.feeder_report import build_feeder_report

    say = (lambda _m: None) if json_out else _say
    files = _own_files(load, pv, prices, hot_water)
    try:
        feeder = read_network(feeder_file) if feeder_file else load_reference_feeder()
        year = year_on_feeder(feeder, seed=seed, pv_minute_model=pv_minute_model, files=files)
        others = {}
        if files is None:  # the embedded year under the other PV minute models, for comparison
            others = {
                m: year_on_feeder(feeder, seed=seed, pv_minute_model=m)
                for m in PV_MINUTE_MODELS
                if m != pv_minute_model
            }
        say("heaters on the no-DR schedule: the controller's spot-price plan, closed loop without PV")
        with direct_client() as client:
            schedule = no_dr_schedule(year, feeder, client, seed=seed)
        report = build_feeder_report(
            year,
            feeder,
            schedule.ewh_p_kw,
            p_min_quantile=p_min_quantile,
            other_years=others,
            progress=say,
        )
    except PlantSimError as exc:
        raise _fail(str(exc)) from None
    except (OSError, ValueError) as exc:
        raise _fail(str(exc)) from None

    if json_out:
        typer.echo(json.dumps(report.to_dict(), indent=2))
        return
    out.mkdir(parents=True, exist_ok=True)
    png = out / "feeder_topology.png"
    from plant_sim.plots.feeder import plot_feeder

    plot_feeder(feeder, png)
    d = report.to_dict()
    width = max(len(k) for k in _PAPER)
    typer.echo(f"\npvdr feeder report ({report.n_days} days from {report.data_start})\n")
    typer.echo(f"{'quantity':<{width}}  {'pvdr':>14}  {'paper / target':>14}")
    typer.echo("-" * (width + 34))
    for key, (paper, fmt) in _PAPER.items():
        typer.echo(f"{key:<{width}}  {fmt(d[key]):>14}  {paper:>14}")
    typer.echo(f"\npeak at {report.peak_load_time}; DACHCZ {report.dachcz_kwp_per_bus:.2f} kWp per bus")
    typer.echo(
        f"p_min_kw from {report.p_min_violating_minutes} minutes over the 3 % rise at "
        f"{', '.join(f'{p:.0f}' for p in report.p_min_penetrations_pct)} % penetration "
        f"(PV minute model {report.pv_minute_model}, quantile {report.p_min_quantile:g})"
    )
    for model, value in report.p_min_kw_by_pv_minute_model.items():
        typer.echo(f"  p_min_kw with the {model} PV minute model: {value:.0f} kW")
    heads = ", ".join(f"bus {b}: {v:.0f} kW" for b, v in report.p_min_head_kw.items())
    typer.echo(f"  p_min_kw per feeder head (controller mode feeder_heads): {heads}")
    typer.echo(f"dropped days (missing-data rule): {len(report.dropped_days) or 'none'}")
    for day in report.dropped_days:
        typer.echo(f"  {day['date']}: {'; '.join(day['reasons'])}")
    typer.echo(f"topology plot: {png}")
    sys.stdout.flush()


_SUMMARY_ROWS = (
    ("pv_energy_kwh", "PV energy available", "{:,.0f} kWh"),
    ("energy_shed_planned_kwh", "PV shed, planned", "{:,.1f} kWh"),
    ("energy_shed_realtime_kwh", "PV shed, real-time guard", "{:,.1f} kWh"),
    ("spot_cost_eur", "spot cost", "{:,.2f} EUR"),
    ("shed_cost_eur", "shedding cost", "{:,.2f} EUR"),
    ("total_cost_eur", "total cost", "{:,.2f} EUR"),
    ("switches_per_ewh_per_day", "switches per EWH per day", "{:.2f}"),
    ("max_voltage_rise_pu", "max voltage rise", "{:.4f} p.u."),
    ("violation_minutes", "minutes over the 3 % rise", "{:d}"),
    ("losses_pct", "losses", "{:.2f} %"),
    ("unmet_hot_water_kwh", "unmet hot water", "{:.3f} kWh"),
    ("forced_on_minutes", "heater-minutes forced on", "{:d}"),
    ("full_tank_stop_minutes", "heater-minutes stopped full", "{:d}"),
    ("missed_control_hours", "missed control hours", "{:d}"),
    ("fallback_hours", "fallback hours", "{:d}"),
    ("wall_seconds", "wall time", "{:.1f} s"),
)


def _print_summary(summary: dict[str, Any]) -> None:
    typer.echo(
        f"\npvdr simulate: {summary['mode']}, {summary['penetration_pct']:.0f} % penetration "
        f"({summary['kwp_per_household']:.3f} kWp per household), {summary['days']} days\n"
    )
    for key, label, fmt in _SUMMARY_ROWS:
        typer.echo(f"  {label:<28} {fmt.format(summary[key]):>16}")


@commands.command("simulate")
def simulate(
    mode: Annotated[str, typer.Option(help="perfect, day_ahead, mpc or no_dr.")] = "mpc",
    penetration: Annotated[float, typer.Option(help="PV penetration, yearly PV / consumption [-].")] = 0.7,
    start: Annotated[str | None, typer.Option(help="First day, YYYY-MM-DD (default: first day).")] = None,
    days: Annotated[int | None, typer.Option(help="Number of days (default: to the end).")] = None,
    out: Annotated[
        Path | None, typer.Option(help="Directory for minutes.parquet, summary.json, plots.")
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    controller_url: Annotated[
        str | None, typer.Option(help="URL of a running `pvdr serve`; default: the app in-process.")
    ] = None,
    token: Annotated[
        str | None, typer.Option(envvar="PVDR_TOKEN", help="Admin bearer token for --controller-url.")
    ] = None,
    feeder_id: Annotated[str | None, typer.Option(help="Feeder id to register (default: unique).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the data, initial SoC and forecast errors.")] = 0,
    c_sw: Annotated[float, typer.Option("--c-sw", help="Switching penalty per action [EUR].")] = 0.0,
    p_min_kw: Annotated[
        float | None,
        typer.Option(
            help="Transformer backflow limit [kW] (default: the one derived for the PV minute model; "
            "-p_max_kw in the controller modes feeder_heads and voltage)."
        ),
    ] = None,
    p_max_kw: Annotated[
        float | None,
        typer.Option(
            help="Peak limit [kW] (default: the feeder's transformer rating in kVA where its file has one, "
            "else the reference's 220)."
        ),
    ] = None,
    ewh_groups: Annotated[
        int | None, typer.Option(help="Number of EWH groups (default: one per heater, individual control).")
    ] = None,
    pv_groups: Annotated[
        int | None, typer.Option(help="Number of PV groups (default: one per PV bus, individual control).")
    ] = None,
    pv_control: Annotated[str, typer.Option(help="auto, ramp or on_off.")] = "auto",
    deadline_s: Annotated[float | None, typer.Option(help="Answer deadline asked for [s].")] = None,
    guard: Annotated[bool, typer.Option(help="Real-time backflow guard at the plant.")] = True,
    feeder_file: Annotated[
        Path | None,
        typer.Option("--feeder", help="Feeder file (JSON) or pandapower net (pandapower.to_json)."),
    ] = None,
    load: LoadOption = None,
    pv: PvOption = None,
    prices: PricesOption = None,
    hot_water: HotWaterOption = None,
    hot_water_season: HotWaterSeasonOption = "flat",
    draw_forecast: Annotated[
        str | None,
        typer.Option(
            help="What the controller is told of each day's hot-water draws: oracle (the true ones) or "
            "learned (each heater's metered delivery of the last 7 days; docs/forecast.md). Default: "
            "learned in modes mpc and day_ahead, oracle in perfect and no_dr.",
            show_default=False,
        ),
    ] = None,
    comfort_floor: Annotated[
        float,
        typer.Option(
            help="Thermostat comfort floor as a share of each tank: below it a heater switches itself on "
            "whatever the command (counted as forced_on_minutes) [-]."
        ),
    ] = 0.0,
    uncertainty: Annotated[
        str,
        typer.Option(
            help="How the controller plans with the PV forecast's spread (modes mpc and day_ahead): "
            "deterministic, scenario, chance or robust (docs/controller.md)."
        ),
    ] = "deterministic",
    scenarios: Annotated[
        int, typer.Option(help="PV scenarios sent with each forecast (uncertainty scenario and chance).")
    ] = N_SCENARIOS_DEFAULT,
    chance_level: Annotated[float, typer.Option(help="Quantile level of uncertainty chance [-].")] = 0.9,
    pv_shed_mode: Annotated[
        str | None,
        typer.Option(
            help="Who sheds the PV: planned (the controller's commands carry its plan's shed) or realtime "
            "(the commands curtail nothing, the guard sheds what the realised PV needs, heaters first). "
            "Default: realtime for an uncertainty mode other than deterministic in modes mpc and day_ahead "
            "with the guard on, else planned (docs/controller.md).",
            show_default=False,
        ),
    ] = None,
    pv_minute_model: Annotated[
        str,
        typer.Option(help="PV at one minute and per bus: wvm, point_sensor or interpolated (docs/data.md)."),
    ] = DEFAULT_PV_MINUTE_MODEL,
    controller_mode: Annotated[
        str,
        typer.Option(help="transformer (the paper's), feeder_heads or voltage (docs/controller.md)."),
    ] = "transformer",
    p_min_head_kw: Annotated[
        str | None,
        typer.Option(
            help="Backflow limit of each feeder head, comma-separated in feeder order [kW] "
            "(controller mode feeder_heads)."
        ),
    ] = None,
    plan_pv: Annotated[
        str,
        typer.Option(
            help="PV the controller plans eq. (1) and the grid limits against: mean (the step means), peak "
            "(each step's largest minute; the step-mean forecasts of mpc/day_ahead use the spike margin "
            "instead) or margin (step mean + the spike margin derived from the year, docs/controller.md)."
        ),
    ] = "mean",
    guard_limit: Annotated[
        str | None,
        typer.Option(
            help="What the real-time guard keeps within its limit: transformer, feeder_heads or voltage "
            "(default: the controller mode's; docs/closed_loop.md)."
        ),
    ] = None,
) -> None:
    """Run the plant against the controller in closed loop (over HTTP, or in-process)."""
    run_simulation(
        SimulateOptions(
            mode=mode,
            penetration=penetration,
            start=start,
            days=days,
            out=out,
            json_out=json_out,
            controller_url=controller_url,
            token=token,
            feeder_id=feeder_id,
            seed=seed,
            c_sw=c_sw,
            p_min_kw=p_min_kw,
            p_max_kw=p_max_kw,
            ewh_groups=ewh_groups,
            pv_groups=pv_groups,
            pv_control=pv_control,
            deadline_s=deadline_s,
            guard=guard,
            feeder_file=feeder_file,
            pv_minute_model=pv_minute_model,
            controller_mode=controller_mode,
            p_min_head_kw=p_min_head_kw,
            plan_pv=plan_pv,
            guard_limit=guard_limit,
            load=load,
            pv=pv,
            prices=prices,
            hot_water=hot_water,
            hot_water_season=_check_season(hot_water_season),
            draw_forecast=draw_forecast,
            comfort_floor=comfort_floor,
            uncertainty=uncertainty,
            n_scenarios=scenarios,
            chance_level=chance_level,
            pv_shed_mode=pv_shed_mode,
        )
    )


@dataclass(frozen=True)
class SimulateOptions:
    """The options of ``pvdr simulate`` (units as its help texts state); the defaults are the command's."""

    mode: str = "mpc"
    penetration: float = 0.7
    start: str | None = None
    days: int | None = None
    out: Path | None = None
    json_out: bool = False
    controller_url: str | None = None
    token: str | None = None
    feeder_id: str | None = None
    seed: int = 0
    c_sw: float = 0.0
    p_min_kw: float | None = None
    p_max_kw: float | None = None
    ewh_groups: int | None = None
    pv_groups: int | None = None
    pv_control: str = "auto"
    deadline_s: float | None = None
    guard: bool = True
    feeder_file: Path | None = None
    pv_minute_model: str = DEFAULT_PV_MINUTE_MODEL
    controller_mode: str = "transformer"
    p_min_head_kw: str | None = None
    plan_pv: str = "mean"
    guard_limit: str | None = None
    load: Path | None = None
    pv: Path | None = None
    prices: Path | None = None
    hot_water: Path | None = None
    hot_water_season: str = "flat"
    draw_forecast: str | None = None
    comfort_floor: float = 0.0
    uncertainty: str = "deterministic"
    n_scenarios: int = N_SCENARIOS_DEFAULT
    chance_level: float = 0.9
    pv_shed_mode: str | None = None


def _head_limits(text: str | None) -> tuple[float, ...]:
    """``--p-min-head-kw`` as numbers [kW]; ``typer.Exit`` naming the option if one is not a number."""
    if not text:
        return ()
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise _fail(f"--p-min-head-kw: comma-separated numbers [kW] expected, got {text!r}") from None


def _default_p_min_kw(o: SimulateOptions) -> float:
    """The transformer's backflow limit when none is given [kW]: the reference feeder's derived ``p_min``
    for the PV minute model in the paper's mode; the transformer's rating reversed (``-p_max_kw``) in the
    feeder-aware modes, whose head rows or voltage rows protect the feeder (docs/decisions.md #19)."""
    if o.controller_mode in ("feeder_heads", "voltage"):
        return -float(o.p_max_kw if o.p_max_kw is not None else REFERENCE_P_MAX_KW)
    return REFERENCE_P_MIN_KW[o.pv_minute_model]


def _is_reference(feeder: Any) -> bool:
    """Whether ``feeder`` is the reference feeder (the one the derived defaults belong to)."""
    from plant_sim.grid.feeder_io import feeder_to_dict, load_reference_feeder

    mine, ref = feeder_to_dict(feeder), feeder_to_dict(load_reference_feeder())
    return bool(
        mine["buses"] == ref["buses"] and mine["lines"] == ref["lines"] and mine["slack"] == ref["slack"]
    )


def run_simulation(o: SimulateOptions) -> None:
    """``pvdr simulate``: the closed loop with options ``o``, its summary printed and written to ``o.out``.

    Raises
    ------
    typer.Exit
        With code 2 and a message naming the option on bad input or a controller error.
    """
    import contextlib
    import secrets

    import httpx
    import numpy as np
    from tqdm import tqdm

    from api.client import ControllerClient
    from api.errors import ControllerClientError
    from plant_sim.devices.ewh import EwhParams
    from plant_sim.grid.feeder_io import load_reference_feeder, read_network
    from plant_sim.inputs.feeder_year import year_on_feeder
    from plant_sim.loop.closed_loop import ClosedLoop, Scenario
    from plant_sim.loop.loop_io import write_results
    from plant_sim.loop.summary import summarise

    files = _own_files(o.load, o.pv, o.prices, o.hot_water)
    try:
        feeder = read_network(o.feeder_file) if o.feeder_file else load_reference_feeder()
        year = year_on_feeder(
            feeder if o.feeder_file else None, seed=o.seed, pv_minute_model=o.pv_minute_model, files=files
        )
        if o.p_max_kw is None:
            o = dataclasses.replace(o, p_max_kw=feeder.p_max_kw)
        if o.p_min_kw is None and o.controller_mode == "transformer" and not _is_reference(feeder):
            raise _fail(
                "--p-min-kw: the derived backflow limit is the reference feeder's; for --feeder "
                f"{o.feeder_file} give one (`pvdr feeder-report --feeder {o.feeder_file}` derives it)"
            )
        if o.p_min_kw is None and o.controller_mode == "transformer" and files is not None:
            raise _fail(
                "--p-min-kw: the derived backflow limit is the embedded year's; with --load/--pv/--prices "
                "give one (`pvdr feeder-report` with the same files derives it)"
            )
        p_min_kw = _default_p_min_kw(o) if o.p_min_kw is None else o.p_min_kw
        start_day = 0
        if o.start is not None:
            try:
                day = np.datetime64(o.start, "D")
            except ValueError:
                raise _fail(f"--start: not a date (YYYY-MM-DD): {o.start!r}") from None
            hit = np.flatnonzero(year.day_start.astype("datetime64[D]") == day)
            if hit.size == 0:
                raise _fail(f"--start: {o.start} is not among the data's kept days (see pvdr feeder-report)")
            start_day = int(hit[0])
        scenario = Scenario(
            mode=o.mode,
            penetration=o.penetration,
            p_min_kw=p_min_kw,
            p_max_kw=float(o.p_max_kw if o.p_max_kw is not None else REFERENCE_P_MAX_KW),
            start_day=start_day,
            n_days=o.days,
            n_ewh_groups=o.ewh_groups,
            n_pv_groups=o.pv_groups,
            pv_control=o.pv_control,
            c_sw_eur=o.c_sw,
            seed=o.seed,
            guard=o.guard,
            deadline_s=o.deadline_s,
            feeder_id=o.feeder_id or f"sim-{o.mode.replace('_', '-')}-{secrets.token_hex(3)}",
            controller_mode=o.controller_mode,
            p_min_head_kw=_head_limits(o.p_min_head_kw),
            plan_pv=o.plan_pv,
            guard_limit=o.guard_limit,
            ewh=EwhParams(hot_water_season=o.hot_water_season, comfort_floor_frac=o.comfort_floor),
            draw_forecast=o.draw_forecast,
            uncertainty=o.uncertainty,
            n_scenarios=o.n_scenarios,
            chance_level=o.chance_level,
            pv_shed_mode=o.pv_shed_mode,
        )
    except (PlantSimError, ValueError, OSError) as exc:
        raise _fail(str(exc)) from None

    with contextlib.ExitStack() as stack:
        if o.controller_url:
            if not o.token:
                raise _fail("--controller-url needs --token (or PVDR_TOKEN): an admin key of that service")
            http = stack.enter_context(httpx.Client(base_url=o.controller_url, timeout=120.0))
            client = ControllerClient(http, o.token, retries=8, backoff_s=0.5)
        else:
            from api.inprocess import in_process_client

            client = stack.enter_context(in_process_client())
        try:
            loop = ClosedLoop(year, feeder, scenario, client)
            n_hours = len(loop.days()) * 24
            bar = stack.enter_context(
                tqdm(total=n_hours, unit="h", desc=f"simulate {o.mode}", disable=None, leave=False)
            )
            result = loop.run(progress=lambda done, total: bar.update(done - bar.n))
        except ControllerClientError as exc:
            raise _fail(f"controller: {exc}") from None
        except ValueError as exc:
            raise _fail(str(exc)) from None
    summary = summarise(result, feeder.has_ewh)
    summary["controller"] = o.controller_url or "in-process"
    summary["plan_pv"] = o.plan_pv
    summary["pv_shed_mode"] = loop.sc.pv_shed_mode
    summary["pv_spike_margin_kw_per_kwp"] = loop.pv_spike_margin_kw_per_kwp
    if o.out is not None:
        write_results(result, summary, o.out)
    if o.json_out:
        typer.echo(json.dumps(summary, indent=2))
    else:
        _print_summary(summary)
        if o.out is not None:
            typer.echo(
                f"\nresults in {o.out}/: minutes.parquet, summary.json, "
                "summer_day.png, ewh_soc.png, pv_forecast_h08.png"
            )


@commands.command("demo")
def demo(
    out: Annotated[Path, typer.Option(help="Directory for the results and plots.")] = Path("out/demo"),
    start: Annotated[str, typer.Option(help="First day of the week, YYYY-MM-DD.")] = "2015-06-15",
    days: Annotated[int, typer.Option(help="Number of days.")] = 7,
    penetration: Annotated[float, typer.Option(help="PV penetration [-].")] = 0.7,
    mode: Annotated[str, typer.Option(help="perfect, day_ahead, mpc or no_dr.")] = "mpc",
) -> None:
    """The closed-loop demo: start `pvdr serve`, run the plant against it over HTTP, stop the service."""
    import tempfile

    from api.auth import ALL_FEEDERS, provision_key
    from api.launch import free_port, launch_service, stop_service, wait_healthy

    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="pvdr-demo-") as tmp:
        url_db = f"sqlite:///{Path(tmp) / 'controller.sqlite'}"
        _, token = provision_key(url_db, "admin", [ALL_FEEDERS], "demo")
        port = free_port()
        url = f"http://127.0.0.1:{port}"
        typer.echo(f"... starting the controller service: pvdr serve --port {port}", err=True)
        log_path = Path(tmp) / "controller.log"
        service = launch_service(port, log_path, ["--database-url", url_db])
        try:
            try:
                wait_healthy(url, service, timeout_s=60.0, poll_s=0.2)
            except RuntimeError as exc:
                log = log_path.read_text(errors="replace")[-4000:]
                raise _fail(f"the controller service did not start: {exc}\n{log}") from None
            typer.echo(f"... plant simulator -> {url}: {mode}, {days} days from {start}", err=True)
            run_simulation(
                SimulateOptions(
                    mode=mode,
                    penetration=penetration,
                    start=start,
                    days=days,
                    out=out,
                    controller_url=url,
                    token=token,
                    feeder_id="demo",
                )
            )
        finally:
            stop_service(service)
            typer.echo("... controller service stopped", err=True)


@contextlib.contextmanager
def _task_progress(desc: str) -> Iterator[tuple[Callable[..., None], Callable[[str], None]]]:
    """A progress bar over the tasks of a pipeline run: ``(on_task, say)`` for it (``say`` writes a line
    above the bar to stderr)."""
    from tqdm import tqdm

    with tqdm(unit="task", desc=desc, disable=None, leave=False) as bar:

        def on_task(task: Any, result: Any, cached: bool) -> None:
            bar.update(1)
            bar.set_postfix_str(("cached " if cached else "") + task.label(), refresh=False)

        yield on_task, lambda m: bar.write(f"... {m}", file=sys.stderr)


@commands.command("reproduce")
def reproduce_cmd(
    out: Annotated[Path, typer.Option(help="Directory for results.json, report.md, the figures.")] = Path(
        "out/reproduce"
    ),
    quick: Annotated[bool, typer.Option("--quick", help="Representative subset (<= 10 min).")] = False,
    smoke: Annotated[bool, typer.Option("--smoke", help="Tiny CI variant (< 1 min).")] = False,
    dask_scheduler: Annotated[
        str | None, typer.Option(help="tcp://HOST:PORT of a running Dask scheduler.")
    ] = None,
    workers: Annotated[int | None, typer.Option(help="Local workers (default: the cores).")] = None,
    engine: Annotated[str, typer.Option(help="dask (LocalCluster), pool or serial.")] = "dask",
    cache: Annotated[Path | None, typer.Option(help="Result cache directory (default OUT/cache).")] = None,
    p_min_kw: Annotated[
        float | None,
        typer.Option(help="Backflow limit [kW] for every configuration (default: derived per PV model)."),
    ] = None,
    p_min_quantile: Annotated[
        float, typer.Option(help="Share of violating minutes allowed above a derived p_min [-] (0: safe).")
    ] = 0.0,
    curtailment_limit_pct: Annotated[
        float,
        typer.Option(
            help="PV shed allowed at the DR hosting capacity [% of the available PV] (EnWG §11 (2))."
        ),
    ] = 3.0,
    pv_minute_model: Annotated[
        str, typer.Option(help="Headline PV minute model: wvm, point_sensor or interpolated.")
    ] = "wvm",
    flexible_energy_kwh_per_day: Annotated[
        float | None,
        typer.Option(
            help="Heaters' daily hot-water energy, feeder total [kWh/day] (default: the data's, 206)."
        ),
    ] = None,
    flex_sensitivity_kwh_per_day: Annotated[
        list[float] | None,
        typer.Option(help="Further flexible energies for Table I as sensitivities [kWh/day] (repeatable)."),
    ] = None,
    sensitivity: Annotated[
        bool,
        typer.Option(
            "--sensitivity/--no-sensitivity", help="Table I under the other PV models and flexible energies."
        ),
    ] = True,
    deadline_s: Annotated[
        float,
        typer.Option(
            help="Answer deadline of every controller request [s]: a wall-clock backstop, the solver's "
            "work limit ends the solves well before it."
        ),
    ] = 300.0,
    controller_modes: Annotated[
        str | None,
        typer.Option(
            help="Controller modes compared, comma-separated (transformer, feeder_heads, voltage; default: "
            "all three in --quick and --smoke, transformer alone in the full run); the paper's "
            "transformer mode is always the headline."
        ),
    ] = None,
    best_mode_studies: Annotated[
        bool | None,
        typer.Option(
            "--best-mode-studies/--no-best-mode-studies",
            help="Grouping, switching penalty and Table II at 70 % also in the best controller mode when it "
            "is not the paper's (default: on in --smoke, off in --quick and the full run, whose time "
            "budgets they exceed).",
            show_default=False,
        ),
    ] = None,
    forecast_uncertainty: Annotated[
        bool,
        typer.Option(
            "--forecast-uncertainty/--no-forecast-uncertainty",
            help="Also compare the uncertainty-aware MPC modes (scenario, chance, robust) with day-ahead and "
            "deterministic MPC, known and learned hot-water demand, 5 seeds, at 70 % and at the DR hosting "
            "capacity (Table II per mode; about 30 min more with --quick, docs/reproduction.md).",
        ),
    ] = False,
    load: LoadOption = None,
    pv: PvOption = None,
    prices: PricesOption = None,
    hot_water: HotWaterOption = None,
) -> None:
    """Reproduce the paper: Tables I and II, the sweeps and every figure (docs/reproduction.md).

    With ``--load --pv --prices`` the study runs on your own year (a whole year, docs/data.md) on the
    reference feeder instead of the embedded one."""

    from api.inprocess import direct_client
    from plant_sim.reproduce.pipeline import Settings
    from plant_sim.reproduce.run import reproduce_to

    if quick and smoke:
        raise _fail("--quick and --smoke exclude each other")
    variant = "smoke" if smoke else "quick" if quick else "full"
    files = _own_files(load, pv, prices, hot_water)
    try:
        settings = Settings(
            user_files=files,
            p_min_kw=p_min_kw,
            p_min_quantile=p_min_quantile,
            curtailment_limit_pct=curtailment_limit_pct,
            pv_minute_model=pv_minute_model,
            flexible_energy_kwh_per_day=flexible_energy_kwh_per_day,
            sensitivity_flexible_energy_kwh_per_day=tuple(flex_sensitivity_kwh_per_day or (360.0,)),
            sensitivity=sensitivity,
            deadline_s=deadline_s,
            controller_modes=(
                None
                if controller_modes is None
                else tuple(m.strip() for m in controller_modes.split(",") if m.strip())
            ),
            best_mode_studies=best_mode_studies,
            forecast_uncertainty=forecast_uncertainty,
        )
    except ValueError as exc:
        raise _fail(str(exc)) from None
    with _task_progress(f"reproduce {variant}") as (on_task, say):
        try:
            paths = reproduce_to(
                out,
                variant,
                client_factory=direct_client,
                engine=engine,
                workers=workers,
                scheduler_address=dask_scheduler,
                cache_dir=cache,
                settings=settings,
                on_task=on_task,
                say=say,
            )
        except (PlantSimError, ValueError, OSError) as exc:
            raise _fail(str(exc)) from None
    typer.echo(f"report: {paths['report']}\nresults: {paths['results']}")


@commands.command("hosting-capacity")
def hosting_capacity_cmd(
    feeder_file: Annotated[
        Path | None,
        typer.Option(
            "--feeder",
            help="The feeder: a feeder file (JSON, docs/feeder.md) or a pandapower net saved by "
            "pandapower.to_json (one MV/LV transformer, cut at its LV bus).",
        ),
    ] = None,
    simbench: Annotated[
        str | None,
        typer.Option(
            "--simbench",
            help="A SimBench grid with its own year of load and PV profiles instead of --feeder, e.g. "
            "1-LV-rural3--0-sw (docs/hosting_capacity.md).",
        ),
    ] = None,
    load: LoadOption = None,
    pv: PvOption = None,
    prices: PricesOption = None,
    hot_water: HotWaterOption = None,
    out: Annotated[Path, typer.Option(help="Directory for report.md, results.json, the figures.")] = Path(
        "out/hosting_capacity"
    ),
    quick: Annotated[
        bool, typer.Option("--quick", help="Search on each season's three sunniest-centred days only.")
    ] = False,
    smoke: Annotated[
        bool, typer.Option("--smoke", help="Two June days, coarse searches (tests only).")
    ] = False,
    controller_modes: Annotated[
        str,
        typer.Option(help="Controller modes compared, comma-separated (transformer, feeder_heads, voltage)."),
    ] = "transformer,feeder_heads,voltage",
    workers: Annotated[int | None, typer.Option(help="Local workers (default: the cores).")] = None,
    engine: Annotated[str, typer.Option(help="dask (LocalCluster), pool or serial.")] = "pool",
    cache: Annotated[Path | None, typer.Option(help="Result cache directory (default OUT/cache).")] = None,
    p_min_quantile: Annotated[
        float, typer.Option(help="Share of violating minutes allowed above the derived p_min [-] (0: safe).")
    ] = 0.0,
    curtailment_limit_pct: Annotated[
        float, typer.Option(help="PV shed allowed at the DR hosting capacity [% of the available PV].")
    ] = 3.0,
    pv_minute_model: Annotated[str, typer.Option(help="wvm, point_sensor or interpolated.")] = "wvm",
    p_max_kw: Annotated[
        float | None,
        typer.Option(help="Transformer import limit [kW] (default: the net's transformer rating, else 220)."),
    ] = None,
    ewh_groups: Annotated[
        int | None, typer.Option(help="EWH groups (default: one per heater, individual control).")
    ] = None,
    pv_groups: Annotated[
        int | None, typer.Option(help="PV groups (default: one per PV bus, individual control).")
    ] = None,
    c_sw: Annotated[float, typer.Option(help="Switching penalty per group action [EUR].")] = 0.0,
    ewh_kw: Annotated[
        float | None, typer.Option(help="Rated power of each heater [kW] (default: 4.5, the reference's).")
    ] = None,
    ewh_storage_h: Annotated[
        float | None,
        typer.Option(help="Each tank in hours of its heater's average demand [h] (default: 24)."),
    ] = None,
    hot_water_season: HotWaterSeasonOption = "flat",
    ewh_share: Annotated[
        float | None,
        typer.Option(
            help="Share of the households served by a heater, whole buses chosen in a seeded order "
            "(default: the network's, a heater on every bus with households)."
        ),
    ] = None,
    pv_distribution: Annotated[
        str,
        typer.Option(help="net (the network's generators, else the households) or even (by households)."),
    ] = "net",
) -> None:
    """Hosting capacity of a feeder with and without DR under each controller mode, the limits to
    configure and the service registration (docs/hosting_capacity.md)."""

    from api.inprocess import direct_client
    from plant_sim.grid.feeder_io import read_network
    from plant_sim.inputs.feeder_year import YEAR_DAYS, year_on_feeder
    from plant_sim.reproduce.hosting_outputs import write_hosting_outputs
    from plant_sim.reproduce.pipeline import Settings
    from plant_sim.reproduce.run import run_pipeline
    from plant_sim.studies.hosting_capacity import hosting_capacity_results

    if quick and smoke:
        raise _fail("--quick and --smoke exclude each other")
    _check_season(hot_water_season)
    if (feeder_file is None) == (simbench is None):
        raise _fail("--feeder or --simbench: give exactly one of them")
    variant = "smoke" if smoke else "quick" if quick else "full"
    own_series = any(x is not None for x in (load, pv, prices))
    files = _own_files(load, pv, prices, hot_water) if own_series or simbench is None else None
    if simbench is not None:
        from plant_sim.inputs.simbench_case import write_simbench_case

        _say(f"SimBench grid {simbench}: the net and its year into {out / 'inputs'}")
        try:
            case = write_simbench_case(simbench, out / "inputs")
        except (PlantSimError, OSError) as exc:
            raise _fail(str(exc)) from None
        feeder_file = case.network
        if not own_series:
            files = _own_files(case.load, case.pv, case.prices, hot_water)
    path = cast(Path, feeder_file)
    if pv_distribution not in ("net", "even"):
        raise _fail(f"--pv-distribution: net or even, got {pv_distribution!r}")
    if ewh_share is not None and not 0.0 < ewh_share <= 1.0:
        raise _fail(f"--ewh-share: must be in (0, 1], got {ewh_share}")
    try:
        feeder = read_network(path)
        if ewh_share is not None or pv_distribution == "even":
            from plant_sim.grid.feeder_io import write_feeder
            from plant_sim.grid.placement import with_even_pv, with_heater_share

            if ewh_share is not None:
                feeder = with_heater_share(feeder, ewh_share)
            if pv_distribution == "even":
                feeder = with_even_pv(feeder)
            path = out / "inputs" / "feeder.json"  # the pipeline and its workers read the feeder studied
            path.parent.mkdir(parents=True, exist_ok=True)
            write_feeder(feeder, path)
        settings = Settings(
            p_min_quantile=p_min_quantile,
            curtailment_limit_pct=curtailment_limit_pct,
            pv_minute_model=pv_minute_model,
            p_max_kw=p_max_kw,
            sensitivity=False,
            controller_modes=tuple(m.strip() for m in controller_modes.split(",") if m.strip()),
            feeder_file=str(path),
            user_files=files,
            table1_only=True,
            closed_loop=_closed_loop_fields(
                ewh_groups, pv_groups, c_sw, ewh_kw, ewh_storage_h, hot_water_season
            ),
        )
    except (PlantSimError, ValueError) as exc:
        raise _fail(str(exc)) from None
    with _task_progress(f"hosting capacity ({variant})") as (on_task, say):
        try:
            table1 = run_pipeline(
                out, variant, client_factory=direct_client, engine=engine, workers=workers,
                cache_dir=cache, settings=settings, on_task=on_task, say=say,
            )  # fmt: skip
            # the pipeline's year (kept in memory)
            year = year_on_feeder(
                feeder,
                seed=settings.data_seed,
                pv_minute_model=pv_minute_model,
                files=files,
                min_days=YEAR_DAYS if files is not None else 1,
            )
            paths = write_hosting_outputs(hosting_capacity_results(table1, feeder, year, direct_client), out)
        except (PlantSimError, ValueError, OSError) as exc:
            raise _fail(str(exc)) from None
    typer.echo(
        f"report: {paths['report']}\nresults: {paths['results']}\nregistration: {paths['registration']}"
    )


def _closed_loop_fields(
    ewh_groups: int | None,
    pv_groups: int | None,
    c_sw: float,
    ewh_kw: float | None,
    ewh_storage_h: float | None,
    hot_water_season: str = "flat",
) -> tuple[tuple[str, Any], ...]:
    """The closed-loop options of ``hosting-capacity`` as :attr:`Settings.closed_loop` pairs (defaults left
    out); ``typer.Exit`` naming the option if one is out of range."""
    import math

    given = {
        "--ewh-groups": (ewh_groups, "n_ewh_groups", lambda v: v >= 1),
        "--pv-groups": (pv_groups, "n_pv_groups", lambda v: v >= 1),
        "--c-sw": (c_sw or None, "c_sw_eur", lambda v: math.isfinite(v) and v >= 0),
        "--ewh-kw": (ewh_kw, "ewh_p_rated_kw", lambda v: math.isfinite(v) and v > 0),
        "--ewh-storage-h": (ewh_storage_h, "ewh_storage_h", lambda v: math.isfinite(v) and v > 0),
    }
    out: list[tuple[str, Any]] = []
    for option, (value, field, ok) in given.items():
        if value is None:
            continue
        if not ok(value):
            bound = ">= 1" if "groups" in option else ">= 0" if option == "--c-sw" else "> 0"
            raise _fail(f"{option}: must be {bound}, got {value}")
        out.append((field, value))
    if hot_water_season != "flat":
        out.append(("ewh_hot_water_season", hot_water_season))
    return tuple(out)


def register(app: typer.Typer) -> None:
    """Add the simulator's commands to the root ``pvdr`` app."""
    app.registered_commands.extend(commands.registered_commands)
