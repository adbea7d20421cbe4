"""A control request's PV spread (``p_scenarios_kw``, ``p_upper_kw``) and its ``uncertainty`` block."""

from __future__ import annotations

import numpy as np
import pytest

from api import schemas as s
from controller.solve import solve
from controller.uncertainty import UncertaintyMode
from tests.api.conftest import control_body
from tests.api.helpers import built

URL = "/v1/feeders/f1/control-requests"


def _issues(r) -> dict[str, str]:
    assert r.status_code == 422, r.text
    return {e["pointer"]: e["detail"] for e in r.json()["errors"]}


def with_spread(hour: int, mode: str, k: int = 3, level: float = 0.9) -> dict:
    body = control_body(hour)
    for fc in body["pv_forecasts"]:
        mean = np.asarray(fc["p_kw"])
        fc["p_scenarios_kw"] = [[float(x) for x in mean * f] for f in np.linspace(0.8, 1.2, k)]
        fc["p_upper_kw"] = [float(x) for x in mean * 1.3]
    body["uncertainty"] = {"mode": mode, "level": level}
    return body


def test_the_scenarios_reach_the_problem() -> None:
    body = s.ControlRequestCreate.model_validate(with_spread(8, "scenario", k=4))
    p = built(body).problem
    u = p.uncertainty
    assert u is not None and u.mode == UncertaintyMode.SCENARIO
    n_pv = len(p.pv_groups)
    assert u.scenarios_kw.shape == (4, n_pv, p.n_steps)
    np.testing.assert_array_equal(u.scenarios_kw[2, 1], body.pv_forecasts[1].p_scenarios_kw[2])
    np.testing.assert_array_equal(u.upper_kw[0], body.pv_forecasts[0].p_upper_kw)
    assert solve(p).schedule is not None  # the built problem solves in its mode


@pytest.mark.parametrize(("mode", "level", "factor"), [("chance", 0.75, 1.1), ("robust", 0.9, 1.3)])
def test_chance_and_robust_are_answered_planned_against_their_curve(mode: str, level: float, factor: float):
    """The service solves and answers the problem planned against the curve (the scenarios' quantile,
    the bound), so a ramp setpoint is the curve minus the shed planned against it."""
    from api.convert.response import control_response, diagnostics
    from api.decision import decide
    from tests.api.helpers import CREATED
    from tests.api.helpers import feeder as stored_feeder

    body = s.ControlRequestCreate.model_validate(with_spread(12, mode, k=3, level=level))
    b = built(body)
    p = b.problem
    assert p.uncertainty is None
    for j, fc in enumerate(body.pv_forecasts):
        want = np.minimum(np.asarray(fc.p_kw) * factor, 60.0)  # 3 scenarios 0.8 / 1.0 / 1.2 x p_kw
        np.testing.assert_allclose(p.pv_groups[j].p_peak_kw, np.maximum(want, fc.p_kw), rtol=1e-12)
    decision = decide(p, None, None)
    resp = control_response(
        feeder_id="f1", interval_start=body.interval_start, cfg=stored_feeder(), problem=p,
        schedule=decision.schedule, diag=diagnostics(p, decision, None, 5.0, [], ["ewh-a", "ewh-b"]),
        control_request_id="rid", created_at=CREATED,
    )  # fmt: skip
    limited = 0
    for j, plan in enumerate(resp.plan.pv):
        for k, (sp, sh) in enumerate(zip(plan.setpoint_kw, plan.shed_kw, strict=True)):
            if sp is not None:
                limited += 1
                assert sp + sh == pytest.approx(p.pv_groups[j].p_peak_kw[k], abs=1e-5)
    assert limited  # the safe rule sheds at noon


def test_without_the_block_the_problem_is_deterministic() -> None:
    body = with_spread(8, "scenario")
    del body["uncertainty"]
    assert built(s.ControlRequestCreate.model_validate(body)).problem.uncertainty is None


def test_a_mode_without_its_series_is_422_naming_it(feeder) -> None:
    body = with_spread(8, "scenario")
    del body["pv_forecasts"][1]["p_scenarios_kw"]
    assert (
        "p_scenarios_kw"
        in _issues(feeder.client.post(URL, json=body, headers=feeder.h()))["#/uncertainty/mode"]
    )
    body = with_spread(8, "robust")
    del body["pv_forecasts"][0]["p_upper_kw"]
    assert (
        "p_upper_kw" in _issues(feeder.client.post(URL, json=body, headers=feeder.h()))["#/uncertainty/mode"]
    )


def test_bad_series_are_422_with_the_field(feeder) -> None:
    body = with_spread(8, "chance")
    body["pv_forecasts"][0]["p_scenarios_kw"][1] = body["pv_forecasts"][0]["p_scenarios_kw"][1][:-1]
    body["pv_forecasts"][1]["p_scenarios_kw"] = body["pv_forecasts"][1]["p_scenarios_kw"][:2]
    noon = 12 * 6 - 48
    body["pv_forecasts"][0]["p_upper_kw"][noon] = body["pv_forecasts"][0]["p_kw"][noon] - 1.0
    issues = _issues(feeder.client.post(URL, json=body, headers=feeder.h()))
    assert "midnight" in issues["#/pv_forecasts/0/p_scenarios_kw/1"]
    assert "different numbers of scenarios" in issues["#/pv_forecasts"]
    assert "below the forecast" in issues[f"#/pv_forecasts/0/p_upper_kw/{noon}"]
    body = with_spread(8, "chance", level=0.3)
    assert "#/uncertainty/level" in _issues(feeder.client.post(URL, json=body, headers=feeder.h()))
    body = with_spread(8, "sometimes")
    assert "#/uncertainty/mode" in _issues(feeder.client.post(URL, json=body, headers=feeder.h()))


def test_a_request_with_spread_is_answered(feeder) -> None:
    r = feeder.client.post(URL, json=with_spread(8, "scenario"), headers=feeder.h())
    assert r.status_code in (200, 201), r.text


def _sunny(hour: int) -> dict:
    """A control request of ``hour`` whose PV forecasts are at their groups' rating (shed planned)."""
    body = control_body(hour)
    for fc in body["pv_forecasts"]:
        fc["p_kw"] = [60.0 if 60 <= k + 6 * hour < 96 else x for k, x in enumerate(fc["p_kw"])]
    return body


def test_realtime_shed_commands_no_curtailment_and_keeps_the_plan(feeder) -> None:
    """``pv_shed_mode: realtime`` answers the same plan, with PV commands that curtail nothing (the plant's
    real-time guard sheds); the default commands the plan's shed."""
    planned = feeder.client.post(URL, json=_sunny(10), headers=feeder.h())
    body = _sunny(10) | {"pv_shed_mode": "realtime"}
    realtime = feeder.client.post(URL.replace("f1", "f2"), json=body, headers=feeder.h())
    assert planned.status_code == 201 and realtime.status_code == 201, (planned.text, realtime.text)
    a, b = planned.json(), realtime.json()
    assert [g["on"] for g in a["plan"]["ewh"]] == [g["on"] for g in b["plan"]["ewh"]]
    assert [g["shed_kw"] for g in a["plan"]["pv"]] == [g["shed_kw"] for g in b["plan"]["pv"]]
    assert max(max(g["shed_kw"]) for g in a["plan"]["pv"]) > 1.0  # the plan sheds
    assert any(x is not None for g in a["plan"]["pv"] for x in g["setpoint_kw"])
    for c in b["commands"]["pv"]:
        assert all(x is None for x in c["setpoint_kw"]) and not any(c["off"])
    assert all(x is None for g in b["plan"]["pv"] for x in g["setpoint_kw"])
    bad = feeder.client.post(URL, json=_sunny(11) | {"pv_shed_mode": "later"}, headers=feeder.h())
    assert "#/pv_shed_mode" in _issues(bad)


def test_the_safe_rule_under_realtime_shed_curtails_nothing_and_says_so() -> None:
    """A fallback answer (the safe rule, no solver outcome) renders the same way as an optimum."""
    from tests.api.helpers import answer

    body = s.ControlRequestCreate.model_validate(_sunny(12))
    answers = {mode: answer(12, body=body, pv_shed_mode=mode) for mode in ("planned", "realtime")}
    planned, realtime = answers["planned"], answers["realtime"]
    assert planned.plan.pv_shed_mode == "planned" and realtime.plan.pv_shed_mode == "realtime"
    assert any(x is not None for c in planned.commands.pv for x in c.setpoint_kw)  # the safe rule sheds
    assert all(x is None for c in realtime.commands.pv for x in c.setpoint_kw)
    assert [g.shed_kw for g in realtime.plan.pv] == [g.shed_kw for g in planned.plan.pv]


def test_the_shed_mode_is_content_and_its_default_hashes_as_a_request_without_it(feeder) -> None:
    import datetime as dt
    import hashlib

    from api.idempotency import request_sha256

    body = s.ControlRequestCreate.model_validate(control_body(8))
    realtime = body.model_copy(update={"pv_shed_mode": "realtime"})
    assert request_sha256(realtime) != request_sha256(body)
    canon = body.model_dump_json(exclude={"deadline_s", "interval_start", "uncertainty", "pv_shed_mode"})
    start = body.interval_start.astimezone(dt.UTC).isoformat()
    assert request_sha256(body) == hashlib.sha256(f"{start}|{canon}".encode()).hexdigest()
    first = feeder.client.post(URL, json=control_body(9), headers=feeder.h())
    assert first.status_code == 201, first.text
    again = feeder.client.post(URL, json=control_body(9) | {"pv_shed_mode": "realtime"}, headers=feeder.h())
    assert again.status_code == 409, again.text  # the same hour, other content
