"""Heaters at a share of the households and PV spread by households, as rules on any feeder."""

from __future__ import annotations

import numpy as np
import pandapower.networks as pn
import pytest
from typer.testing import CliRunner

from plant_sim.grid.feeder_io import from_pandapower, load_reference_feeder
from plant_sim.grid.placement import with_even_pv, with_heater_share
from pvdr.cli import app


@pytest.mark.parametrize("share", [0.05, 0.3, 0.5, 0.99, 1.0])
def test_heaters_serve_the_share_with_whole_buses(share):
    """The buses with heaters serve at least the share of the households, and without the last bus chosen
    they would serve less; share 1 is every bus with households."""
    feeder = from_pandapower(pn.create_kerber_dorfnetz())
    got = with_heater_share(feeder, share, seed=3)
    hh = got.households
    served = int(hh[got.has_ewh].sum())
    target = int(np.ceil(share * hh.sum() - 1e-9))
    assert served >= target
    assert served - int(hh[got.has_ewh].min()) < target
    assert not np.any(got.has_ewh & (hh == 0))
    if share == 1.0:
        assert np.array_equal(got.has_ewh, hh > 0)
    assert np.array_equal(got.households, feeder.households) and np.array_equal(got.pv_share, feeder.pv_share)


def test_the_choice_is_seeded_and_the_reference_keeps_its_households():
    feeder = load_reference_feeder()
    a, b = with_heater_share(feeder, 0.5, seed=1), with_heater_share(feeder, 0.5, seed=1)
    assert np.array_equal(a.has_ewh, b.has_ewh) and int(a.has_ewh.sum()) == 10
    assert not np.array_equal(a.has_ewh, with_heater_share(feeder, 0.5, seed=2).has_ewh)
    with pytest.raises(ValueError, match=r"ewh_share must be in \(0, 1\]"):
        with_heater_share(feeder, 0.0)


def test_even_pv_follows_the_households():
    net = pn.create_kerber_landnetz_kabel_1()
    far = int(net.load.bus.iloc[-1])
    import pandapower as pp

    pp.create_sgen(net, far, p_mw=0.05)
    uneven = from_pandapower(net)
    assert uneven.pv_share.max() == pytest.approx(1.0)
    even = with_even_pv(uneven)
    assert np.allclose(even.pv_share, even.households / even.households.sum())


def test_bad_placement_options_exit_2_naming_them(tmp_path):
    import pandapower as pp

    path = tmp_path / "landnetz.json"
    pp.to_json(pn.create_kerber_landnetz_kabel_1(), str(path))
    for option, value, message in (
        ("--ewh-share", "1.5", "--ewh-share: must be in (0, 1]"),
        ("--pv-distribution", "flat", "--pv-distribution: net or even"),
    ):
        res = CliRunner().invoke(
            app, ["hosting-capacity", "--feeder", str(path), option, value, "--out", str(tmp_path)]
        )
        assert res.exit_code == 2 and message in res.output


def test_hosting_capacity_studies_the_placed_feeder(tmp_path):
    """With --ewh-share and --pv-distribution even the study runs on the feeder written to OUT/inputs."""
    import json

    import pandapower as pp

    from plant_sim.grid.feeder_io import read_network

    path = tmp_path / "landnetz.json"
    pp.to_json(pn.create_kerber_landnetz_kabel_1(), str(path))
    out = tmp_path / "hc"
    res = CliRunner().invoke(
        app,
        ["hosting-capacity", "--feeder", str(path), "--ewh-share", "0.5", "--pv-distribution", "even",
         "--controller-modes", "transformer", "--smoke", "--engine", "serial", "--out", str(out)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    placed = read_network(out / "inputs" / "feeder.json")
    r = json.loads((out / "results.json").read_text())
    assert r["inputs"]["heaters"] == int(placed.has_ewh.sum()) == 4  # 8 one-household buses, half served
    assert r["inputs"]["feeder_file"] == str(out / "inputs" / "feeder.json")
