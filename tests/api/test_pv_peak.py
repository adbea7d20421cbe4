"""The PV peak of a control request (``p_peak_kw``) and the feeder's spike margin."""

from __future__ import annotations

import numpy as np
import pytest

from api import schemas as s
from api.convert.problem import margin_peak_kw
from api.convert.response import control_response, diagnostics
from api.decision import decide
from tests.api.conftest import control_body, feeder_config
from tests.api.helpers import CREATED, built, request
from tests.api.helpers import feeder as stored_feeder

URL = "/v1/feeders/f1/control-requests"
PROBLEM = "application/problem+json"


def _issues(r) -> dict[str, str]:
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith(PROBLEM), r.text
    return {e["pointer"]: e["detail"] for e in r.json()["errors"]}


def with_peak(hour: int, spike_kw: float, group: int = 0) -> dict:
    body = control_body(hour)
    mean = np.asarray(body["pv_forecasts"][group]["p_kw"])
    body["pv_forecasts"][group]["p_peak_kw"] = [
        float(x) for x in np.minimum(mean + spike_kw * (mean > 0), 60.0)
    ]
    return body


def test_the_request_peak_reaches_the_problem():
    body = s.ControlRequestCreate.model_validate(with_peak(8, 5.0))
    p = built(body).problem
    np.testing.assert_array_equal(p.pv_groups[0].p_peak_kw, body.pv_forecasts[0].p_peak_kw)
    np.testing.assert_array_equal(p.pv_groups[0].p_forecast_kw, body.pv_forecasts[0].p_kw)
    assert p.pv_groups[1].p_peak_kw is None  # no peak, margin 0: the mean


def test_without_peak_and_margin_the_problem_is_unchanged():
    p = built(request(8)).problem
    assert all(g.p_peak_kw is None for g in p.pv_groups)


def test_margin_peak_kw():
    mean = np.array([0.0, 1.0, 9.5, 12.0])
    # 10 kWp, 0.2 kW/kWp: +2 kW where there is PV, capped at the rating, the mean where above it
    assert margin_peak_kw(mean, 10.0, 0.2).tolist() == [0.0, 3.0, 10.0, 12.0]
    assert margin_peak_kw(mean, 10.0, 0.0) is None


def test_the_feeder_margin_gives_the_peak_when_the_request_has_none():
    cfg = s.FeederPublic(
        **(feeder_config("f1") | {"pv_spike_margin_kw_per_kwp": 0.1}),
        config_version=1,
        created_at=CREATED,
        updated_at=CREATED,
    )
    from api.convert.problem import build_problem
    from tests.api.conftest import PRICES

    body = s.ControlRequestCreate.model_validate(with_peak(8, 2.0, group=1))
    p = build_problem(body, cfg, PRICES, None, "fast", 5.0).problem
    mean0 = np.asarray(body.pv_forecasts[0].p_kw)
    np.testing.assert_allclose(
        p.pv_groups[0].p_peak_kw, np.where(mean0 > 0, np.minimum(mean0 + 6.0, 60.0), 0.0)
    )
    # the request's own peak wins over the margin
    np.testing.assert_array_equal(p.pv_groups[1].p_peak_kw, body.pv_forecasts[1].p_peak_kw)


def test_a_ramp_setpoint_is_the_peak_minus_the_shed():
    body = s.ControlRequestCreate.model_validate(with_peak(8, 20.0))
    b = built(body)
    decision = decide(b.problem, None, None)
    resp = control_response(
        feeder_id="f1",
        interval_start=body.interval_start,
        cfg=stored_feeder(),
        problem=b.problem,
        schedule=decision.schedule,
        diag=diagnostics(b.problem, decision, None, 5.0, [], ["ewh-a", "ewh-b"]),
        control_request_id="rid",
        created_at=CREATED,
    )
    plan = resp.plan.pv[0]
    peak = np.asarray(body.pv_forecasts[0].p_peak_kw)
    limited = [k for k, sp in enumerate(plan.setpoint_kw) if sp is not None]
    assert limited  # the safe rule sheds at noon
    for k in limited:
        assert plan.setpoint_kw[k] == pytest.approx(peak[k] - plan.shed_kw[k], abs=1e-5)


def test_bad_peaks_are_422_with_the_field(feeder):
    body = with_peak(8, 5.0)
    peak = body["pv_forecasts"][0]["p_peak_kw"]
    noon = 12 * 6 - 48
    peak[noon] = body["pv_forecasts"][0]["p_kw"][noon] - 1.0  # below the mean
    peak[noon + 1] = 61.0  # above the 60 kWp rating
    r = feeder.client.post(URL, json=body, headers=feeder.h())
    issues = _issues(r)
    assert "below the step's mean" in issues[f"#/pv_forecasts/0/p_peak_kw/{noon}"]
    assert "exceeds the group's p_rated_kw" in issues[f"#/pv_forecasts/0/p_peak_kw/{noon + 1}"]
    body = with_peak(8, 5.0)
    body["pv_forecasts"][0]["p_peak_kw"] = body["pv_forecasts"][0]["p_peak_kw"][:-2]
    issues = _issues(feeder.client.post(URL, json=body, headers=feeder.h()))
    assert "one peak per step" in issues["#/pv_forecasts/0/p_peak_kw"]
    body = with_peak(8, 5.0)
    body["pv_forecasts"][0]["p_peak_kw"][3] = -1.0
    assert "#/pv_forecasts/0/p_peak_kw/3" in _issues(feeder.client.post(URL, json=body, headers=feeder.h()))
    assert feeder.client.get("/v1/feeders/f1/plan", headers=feeder.h()).status_code == 404


@pytest.mark.parametrize("value", [-0.1, 1.5, "0.1"])
def test_bad_margin_is_422_with_the_field(env, value):
    cfg = feeder_config("f9") | {"pv_spike_margin_kw_per_kwp": value}
    r = env.client.post("/v1/feeders", json=cfg, headers=env.h())
    assert "#/pv_spike_margin_kw_per_kwp" in _issues(r)


def test_a_request_with_peaks_is_answered(feeder):
    r = feeder.client.post(URL, json=with_peak(8, 10.0), headers=feeder.h())
    assert r.status_code in (200, 201), r.text
    cfg = feeder_config("f9") | {"pv_spike_margin_kw_per_kwp": 0.15}
    r = feeder.client.post("/v1/feeders", json=cfg, headers=feeder.h())
    assert r.status_code == 201, r.text
    assert r.json()["pv_spike_margin_kw_per_kwp"] == 0.15
