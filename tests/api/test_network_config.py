"""A feeder registered with its network for the feeder-aware controller modes: a valid network round-trips,
and every bad network, group placement or feeder-head entry is a 422 naming the field, with nothing stored."""

from __future__ import annotations

import copy

import pytest

from tests.api.conftest import feeder_config


def networked(mode: str = "voltage") -> dict:
    """``feeder_config`` on two feeders of three buses each from slack bus 0 (0-1-2-3 and 0-4-5-6)."""
    cfg = feeder_config("n1")
    lines = [(0, 1), (1, 2), (2, 3), (0, 4), (4, 5), (5, 6)]
    cfg["network"] = {
        "slack_bus": 0,
        "buses": [{"bus_id": b} for b in range(7)],
        "lines": [{"from_bus": a, "to_bus": b, "r_ohm": 0.05, "x_ohm": 0.02} for a, b in lines],
    }
    cfg["controller_mode"] = mode
    cfg["ewh_groups"][0]["buses"] = [{"bus_id": 1, "share": 0.2}, {"bus_id": 3, "share": 0.8}]
    cfg["ewh_groups"][1]["buses"] = [{"bus_id": 6, "share": 1.0}]
    cfg["pv_groups"][0]["buses"] = [{"bus_id": b, "share": 1 / 3} for b in (1, 2, 3)]
    cfg["pv_groups"][1]["buses"] = [{"bus_id": b, "share": 1 / 3} for b in (4, 5, 6)]
    cfg["feeder_heads"] = [
        {"head_bus": 1, "p_min_kw": -40.0, "p_max_kw": 120.0},
        {"head_bus": 4, "p_min_kw": -40.0, "p_max_kw": 120.0},
    ]
    return cfg


@pytest.mark.parametrize("mode", ["transformer", "feeder_heads", "voltage"])
def test_a_networked_feeder_round_trips(env, mode):
    cfg = networked(mode)
    r = env.client.post("/v1/feeders", json=cfg, headers=env.h())
    assert r.status_code == 201, r.text
    got = env.client.get("/v1/feeders/n1", headers=env.h()).json()
    assert got["controller_mode"] == mode
    assert got["network"]["lines"][3] == {"from_bus": 0, "to_bus": 4, "r_ohm": 0.05, "x_ohm": 0.02}
    assert got["ewh_groups"][0]["buses"] == cfg["ewh_groups"][0]["buses"]


def test_a_feeder_without_network_keeps_the_transformer_mode(env):
    r = env.client.post("/v1/feeders", json=feeder_config("plain"), headers=env.h())
    assert r.status_code == 201
    body = r.json()
    assert body["controller_mode"] == "transformer" and body["network"] is None and body["feeder_heads"] == []


def _bad(edit) -> dict:
    cfg = copy.deepcopy(networked())
    edit(cfg)
    return cfg


def _set(path: list, value):
    def edit(cfg):
        node = cfg
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return edit


HEATER_BUS = ["ewh_groups", 1, "buses", 0, "bus_id"]

CASES = {
    "disconnected bus": (
        lambda c: c["network"]["buses"].append({"bus_id": 9}),
        "#/network/buses/7/bus_id",
    ),
    "negative impedance": (_set(["network", "lines", 2, "r_ohm"], -0.1), "#/network/lines/2/r_ohm"),
    "zero impedance": (
        _set(["network", "lines", 1], {"from_bus": 1, "to_bus": 2, "r_ohm": 0.0, "x_ohm": 0.0}),
        "#/network/lines/1",
    ),
    "line to unknown bus": (_set(["network", "lines", 5, "to_bus"], 42), "#/network/lines/5/to_bus"),
    "loop": (
        lambda c: c["network"]["lines"].append({"from_bus": 3, "to_bus": 6, "r_ohm": 0.1, "x_ohm": 0.0}),
        "#/network/lines/6",
    ),
    "slack not a bus": (_set(["network", "slack_bus"], 99), "#/network/slack_bus"),
    "heater at unknown bus": (_set(HEATER_BUS, 17), "#/ewh_groups/1/buses/0/bus_id"),
    "heater at the slack": (_set(HEATER_BUS, 0), "#/ewh_groups/1/buses/0/bus_id"),
    "shares not summing to 1": (_set(["ewh_groups", 0, "buses", 0, "share"], 0.5), "#/ewh_groups/0/buses"),
    "pv group without buses": (_set(["pv_groups", 0, "buses"], []), "#/pv_groups/0/buses"),
    "voltage mode without network": (_set(["network"], None), "#/network"),
    "head at a bus inside a feeder": (_set(["feeder_heads", 0, "head_bus"], 2), "#/feeder_heads/0/head_bus"),
    "head limits reversed": (_set(["feeder_heads", 1, "p_min_kw"], 500.0), "#/feeder_heads/1/p_max_kw"),
    "margin above limit": (_set(["v_margin_pu"], 0.05), "#/v_margin_pu"),
    "load shares not summing to 1": (
        _set(["network", "buses", 2, "load_share"], 0.4),
        "#/network/buses",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_bad_network_section_is_422_at_its_field_and_nothing_is_stored(env, case):
    edit, where = CASES[case]
    r = env.client.post("/v1/feeders", json=_bad(edit), headers=env.h())
    assert r.status_code == 422, r.text
    pointers = [e["pointer"] for e in r.json()["errors"]]
    assert where in pointers, pointers
    assert env.client.get("/v1/feeders/n1", headers=env.h()).status_code == 404


def test_feeder_heads_mode_needs_limits_for_every_feeder(env):
    cfg = networked("feeder_heads")
    cfg["feeder_heads"] = cfg["feeder_heads"][:1]
    r = env.client.post("/v1/feeders", json=cfg, headers=env.h())
    assert r.status_code == 422
    assert any(e["pointer"] == "#/feeder_heads" and "[4]" in e["detail"] for e in r.json()["errors"])


def test_an_update_is_checked_too(env):
    assert env.client.post("/v1/feeders", json=networked(), headers=env.h()).status_code == 201
    cfg = networked()
    del cfg["feeder_id"]
    cfg["network"]["lines"][0]["to_bus"] = 77
    r = env.client.put("/v1/feeders/n1", json=cfg, headers=env.h())
    assert r.status_code == 422
    assert "#/network/lines/0/to_bus" in [e["pointer"] for e in r.json()["errors"]]
    assert env.client.get("/v1/feeders/n1", headers=env.h()).json()["config_version"] == 1


def test_feeder_head_measurements_must_name_the_feeders_heads(env):
    from tests.api.conftest import DAY, PRICES, control_body

    cfg = networked("feeder_heads")
    assert env.client.post("/v1/feeders", json=cfg, headers=env.h()).status_code == 201
    env.client.put(f"/v1/feeders/n1/prices/{DAY}", json={"price_eur_per_mwh": PRICES}, headers=env.h())
    url = "/v1/feeders/n1/control-requests"
    body = control_body(8) | {"p_feeder_heads_measured_kw": [{"head_bus": 2, "p_kw": -3.0}]}
    r = env.client.post(url, json=body, headers=env.h())
    assert r.status_code == 422
    assert [e["pointer"] for e in r.json()["errors"]] == ["#/p_feeder_heads_measured_kw/0/head_bus"]
    body["p_feeder_heads_measured_kw"] = [{"head_bus": 1, "p_kw": -3.0}, {"head_bus": 4, "p_kw": 5.5}]
    r = env.client.post(url, json=body, headers=env.h())
    assert r.status_code == 201, r.text
