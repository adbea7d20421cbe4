"""controller.network: validation issues with field paths, tree structure, feeder membership."""

from __future__ import annotations

import numpy as np
import pytest

from controller.errors import ProblemValidationError
from controller.network import NO_FEEDER, RadialNetwork, feeder_of_bus, validate_network

# Two feeders from busbar 0: 0-1-2-3 with a branch 2-4, and 0-5-6.
BUSES = [0, 1, 2, 3, 4, 5, 6]
LINES = [(0, 1), (1, 2), (2, 3), (2, 4), (0, 5), (5, 6)]
R_OHM = [0.02, 0.01, 0.015, 0.03, 0.025, 0.01]
X_OHM = [0.008, 0.004, 0.004, 0.004, 0.009, 0.003]


def network(**overrides) -> RadialNetwork:
    args = dict(
        bus_ids=BUSES,
        line_from=[a for a, _ in LINES],
        line_to=[b for _, b in LINES],
        line_r_ohm=R_OHM,
        line_x_ohm=X_OHM,
        slack_bus=0,
    )
    args.update(overrides)
    return RadialNetwork(**args)


def issues_of(**overrides) -> dict[str, str]:
    """``{field: problem}`` of the issues raised for a network built with ``overrides``."""
    with pytest.raises(ProblemValidationError) as err:
        network(**overrides)
    return {i.field: i.problem for i in err.value.issues}


def test_valid_network_and_its_orderings():
    net = network()
    assert net.n_bus == 7 and net.n_line == 6 and net.v_nom_v == 400.0
    assert net.injection_bus_ids.tolist() == [1, 2, 3, 4, 5, 6]
    assert net.injection_columns([6, 1, 1]).tolist() == [5, 0, 0]
    assert validate_network(BUSES, [a for a, _ in LINES], [b for _, b in LINES], R_OHM, X_OHM, 0) == []


def test_arrays_are_read_only_copies():
    r = np.array(R_OHM)
    net = network(line_r_ohm=r)
    r[0] = 99.0  # the caller's array stays writable and does not reach the network
    assert net.line_r_ohm[0] == 0.02
    with pytest.raises(ValueError):
        net.line_r_ohm[0] = 1.0


def test_feeder_membership_follows_the_first_line_out_of_the_slack():
    net = network()
    assert net.head_lines.tolist() == [0, 4]
    assert net.feeder_of_bus.tolist() == [NO_FEEDER, 0, 0, 0, 0, 1, 1]
    assert [b.tolist() for b in net.feeder_buses()] == [[1, 2, 3, 4], [5, 6]]
    assert feeder_of_bus(net, [6, 0, 4]).tolist() == [1, NO_FEEDER, 0]
    # Line direction does not matter, nor does the line order beyond the heads.
    flipped = network(line_from=[1, 2, 3, 4, 5, 6], line_to=[0, 1, 2, 2, 0, 5])
    assert flipped.feeder_of_bus.tolist() == net.feeder_of_bus.tolist()


def test_tree_far_ends_and_path_incidence():
    net = network()
    assert net.far_end_bus_ids.tolist() == [3, 4, 6]
    assert net.parent_line[4] == (2, 3)
    # Rows: buses 1..6; bus 4's path is lines 0, 1, 3.
    assert net.path_incidence[3].tolist() == [1, 1, 0, 1, 0, 0]
    assert net.path_incidence.sum(axis=1).tolist() == [1, 2, 3, 3, 1, 2]


def test_unknown_bus_in_the_feeder_query_is_named():
    with pytest.raises(ProblemValidationError) as err:
        feeder_of_bus(network(), [1, 42])
    assert [i.field for i in err.value.issues] == ["bus_ids[1]"]
    with pytest.raises(ProblemValidationError) as err:
        network().injection_columns([0])
    assert err.value.issues[0].field == "bus_ids[0]"


def test_duplicate_bus():
    issues = issues_of(
        bus_ids=[0, 1, 2, 3, 4, 5, 6, 2], line_from=[0, 1, 2, 2, 0, 5], line_to=[1, 2, 3, 4, 5, 6]
    )
    assert "duplicate bus id 2" in issues["buses[7]"]


def test_line_to_unknown_bus():
    issues = issues_of(line_to=[1, 2, 3, 42, 5, 6])
    assert "42 is not a bus" in issues["lines[3].to_bus"]
    assert "bus 4 is not connected" in issues["buses[4]"]  # bus 4 lost its only line


def test_zero_and_negative_impedance():
    issues = issues_of(
        line_r_ohm=[0.0, -0.01, 0.015, 0.03, np.nan, 0.01],
        line_x_ohm=[0.0, 0.004, 0.004, 0.004, 0.009, 0.003],
    )
    assert "zero impedance" in issues["lines[0]"]
    assert "got -0.01" in issues["lines[1].r_ohm"]
    assert "lines[4].r_ohm" in issues
    # Pure reactance is a valid line.
    assert network(line_r_ohm=[0.0, 0.01, 0.015, 0.03, 0.025, 0.01]).n_line == 6


def test_loop_and_parallel_line_are_not_radial():
    loop = issues_of(
        line_from=[0, 1, 2, 2, 0, 5, 3],
        line_to=[1, 2, 3, 4, 5, 6, 6],
        line_r_ohm=[*R_OHM, 0.01],
        line_x_ohm=[*X_OHM, 0.01],
    )
    assert "closes a loop between bus 3 and bus 6" in loop["lines[6]"]
    parallel = issues_of(
        line_from=[0, 1, 2, 2, 0, 5, 1],
        line_to=[1, 2, 3, 4, 5, 6, 0],
        line_r_ohm=[*R_OHM, 0.01],
        line_x_ohm=[*X_OHM, 0.01],
    )
    assert "closes a loop" in parallel["lines[6]"]


def test_disconnected_bus_and_self_loop():
    issues = issues_of(bus_ids=[*BUSES, 7])
    assert issues == {"buses[7]": "bus 7 is not connected to the slack bus"}
    issues = issues_of(line_to=[1, 2, 3, 2, 5, 6])
    assert "connects bus 2 to itself" in issues["lines[3]"]


def test_slack_voltage_and_transformer_fields():
    issues = issues_of(slack_bus=9, v_nom_v=0.0, transformer_r_ohm=-1.0)
    assert set(issues) >= {"slack_bus", "v_nom_v", "transformer_r_ohm"}


def test_every_issue_is_raised_at_once():
    issues = issues_of(
        bus_ids=[0, 1, 2, 3, 4, 5, 6, 6],
        line_to=[1, 2, 3, 4, 5, 77],
        line_r_ohm=[0.02, 0.01, -0.015, 0.03, 0.025, 0.01],
    )
    assert set(issues) == {"buses[7]", "lines[5].to_bus", "lines[2].r_ohm", "buses[6]"}


def test_ragged_line_arrays():
    issues = issues_of(line_r_ohm=R_OHM[:-1])
    assert list(issues) == ["lines"]
