"""``--hot-water-season`` on ``simulate`` and ``hosting-capacity``: checked, and carried into the study."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from pvdr.cli import app


@pytest.mark.parametrize("command", ["simulate", "hosting-capacity"])
def test_an_unknown_season_is_refused_naming_the_option(command, tmp_path):
    args = [command, "--hot-water-season", "monsoon"]
    if command == "hosting-capacity":
        args += ["--smoke", "--out", str(tmp_path / "out")]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2
    assert "--hot-water-season" in res.output and "flat, seasonal" in res.output
    assert "Traceback" not in res.output


def test_the_season_goes_into_every_closed_loop_task_of_a_study():
    from plant_sim.devices.ewh import ewh_params_from_fields
    from plant_sim.reproduce.pipeline import Settings
    from pvdr.simulator_commands import _closed_loop_fields

    fields = _closed_loop_fields(None, None, 0.0, None, None, "seasonal")
    assert fields == (("ewh_hot_water_season", "seasonal"),)
    assert Settings(closed_loop=fields).closed_loop == fields  # a field the study accepts
    assert ewh_params_from_fields(dict(fields)).hot_water_season == "seasonal"
    assert _closed_loop_fields(None, None, 0.0, None, None, "flat") == ()  # the default is left out


def test_an_unknown_draw_forecast_is_refused_naming_it():
    res = CliRunner().invoke(app, ["simulate", "--draw-forecast", "psychic", "--days", "1"])
    assert res.exit_code == 2
    assert "draw_forecast" in res.output and "oracle" in res.output and "Traceback" not in res.output
