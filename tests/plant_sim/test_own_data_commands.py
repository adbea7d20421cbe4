"""A user's own load, PV and price files through ``simulate``, ``reproduce`` and ``hosting-capacity``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from plant_sim.inputs.data_io import write_user_files
from plant_sim.inputs.reference_data import load_reference_year, select_days
from pvdr.cli import app

START = "2015-06-20"


@pytest.fixture(scope="module")
def two_days(tmp_path_factory):
    """Two June days of the embedded year on the reference feeder, in the user-file format (CSV)."""
    year = load_reference_year()
    d0 = int(np.flatnonzero(year.dates == np.datetime64(START))[0])
    days = select_days(year, d0, 2)
    return days, write_user_files(days, tmp_path_factory.mktemp("own"))


def _own(paths) -> list[str]:
    return ["--load", str(paths["load"]), "--pv", str(paths["pv"]), "--prices", str(paths["price"])]


def test_simulate_runs_on_own_files(two_days):
    days, paths = two_days
    res = CliRunner().invoke(
        app,
        ["simulate", *_own(paths), "--mode", "perfect", "--penetration", "0.5", "--p-min-kw", "-150",
         "--start", START, "--days", "1", "--json"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    s = json.loads(res.output[res.output.index("{") :])
    load_kwh = float(days.p_load_kw[:1440].sum()) / 60.0  # the file's first day, all buses
    assert s["consumption_kwh"] == pytest.approx(load_kwh + s["ewh_energy_kwh"], rel=1e-6)
    assert s["unmet_hot_water_kwh"] == 0.0


def test_simulate_on_own_files_asks_for_the_backflow_limit(two_days):
    _, paths = two_days
    res = CliRunner().invoke(app, ["simulate", *_own(paths), "--mode", "perfect", "--days", "1"])
    assert res.exit_code == 2 and "--p-min-kw" in res.output and "embedded year" in res.output


@pytest.mark.parametrize("command", ["simulate", "reproduce", "hosting-capacity"])
def test_own_files_go_together(two_days, command, tmp_path):
    _, paths = two_days
    args = [command, "--load", str(paths["load"]), "--out", str(tmp_path)]
    if command == "hosting-capacity":
        args += ["--simbench", "1-LV-rural1--0-sw"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2 and "--load, --pv and --prices go together" in res.output


def test_a_missing_own_file_is_named(two_days, tmp_path):
    _, paths = two_days
    args = ["simulate", "--load", str(tmp_path / "nope.csv"), "--pv", str(paths["pv"]), "--prices",
            str(paths["price"]), "--p-min-kw", "-150"]  # fmt: skip
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2 and "nope.csv: no such file (the load file)" in res.output


@pytest.mark.parametrize("command", ["reproduce", "hosting-capacity"])
def test_yearly_studies_refuse_files_shorter_than_a_year(two_days, command, tmp_path):
    from plant_sim.grid.feeder_io import load_reference_feeder, write_feeder

    _, paths = two_days
    args = [command, *_own(paths), "--smoke", "--engine", "serial", "--out", str(tmp_path / "o")]
    if command == "hosting-capacity":
        write_feeder(load_reference_feeder(), tmp_path / "feeder.json")
        args += ["--feeder", str(tmp_path / "feeder.json")]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "load.csv" in res.output and "covers 2.0 days" in res.output and "365" in res.output


def test_hosting_capacity_takes_one_feeder(tmp_path):
    res = CliRunner().invoke(app, ["hosting-capacity", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--feeder or --simbench" in res.output
    res = CliRunner().invoke(
        app,
        ["hosting-capacity", "--feeder", "x.json", "--simbench", "1-LV-rural1--0-sw", "--out", str(tmp_path)],
    )
    assert res.exit_code == 2 and "exactly one" in res.output
