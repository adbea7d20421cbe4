"""api.store: each resource's storage inside the caller's session (SQLite and PostgreSQL)."""

from __future__ import annotations

import datetime as dt

import pytest

from api import db
from api import schemas as s
from api.problems import Conflict, NotFound
from api.store.commands import CommandStore, command_record, command_steps
from api.store.control_requests import ControlRequestStore
from api.store.feeders import FeederStore, feeder_public
from api.store.prices import PriceStore
from tests.api.conftest import BOTH_BACKENDS, DAY, PRICES, at_hour, feeder_config
from tests.api.helpers import answer

T0 = dt.datetime(2026, 6, 1, 6, tzinfo=dt.UTC)

pytestmark = BOTH_BACKENDS


@pytest.fixture
def session(database_url):
    engine = db.make_engine(database_url)
    db.upgrade(engine)
    with db.make_sessionmaker(engine)() as session:
        yield session
    engine.dispose()


def _feeders(session, *ids: str) -> FeederStore:
    store = FeederStore(session)
    for fid in ids:
        store.add(s.FeederCreate.model_validate(feeder_config(fid)), T0)
    session.commit()
    return store


def test_feeders_add_require_replace_and_page(session):
    store = _feeders(session, "f2", "f1", "f3")
    with pytest.raises(Conflict):
        store.add(s.FeederCreate.model_validate(feeder_config("f1")), T0)
    public = feeder_public(store.require("f1"))
    assert (public.feeder_id, public.config_version, public.created_at) == ("f1", 1, T0)
    with pytest.raises(NotFound, match="feeder 'zz' is not registered"):
        store.require("zz")
    cfg = feeder_config()
    cfg.pop("feeder_id")
    cfg["c_sw_eur"] = 0.5
    later = T0 + dt.timedelta(hours=1)
    row = store.replace("f1", s.FeederUpdate.model_validate(cfg), later)
    assert (row.config_version, row.updated_at, feeder_public(row).c_sw_eur) == (2, later, 0.5)
    rows, total = store.page(None, 2, 1)
    assert [r.feeder_id for r in rows] == ["f2", "f3"] and total == 3
    rows, total = store.page(frozenset({"f3", "zz"}), 10, 0)
    assert [r.feeder_id for r in rows] == ["f3"] and total == 1


def test_prices_put_replace_and_read(session):
    _feeders(session, "f1")
    store = PriceStore(session)
    assert store.day_eur_per_mwh("f1", DAY) is None
    with pytest.raises(NotFound, match="no prices stored for feeder 'f1' on 2026-06-01"):
        store.require("f1", DAY)
    store.put("f1", DAY, PRICES, T0)
    store.put("f1", DAY, [1.0] * 24, T0 + dt.timedelta(minutes=5))
    assert store.day_eur_per_mwh("f1", DAY) == [1.0] * 24
    assert store.require("f1", DAY).updated_at == T0 + dt.timedelta(minutes=5)


def _row(ans: s.ControlResponse, key: str | None) -> db.ControlRequestRow:
    return db.ControlRequestRow(
        control_request_id=ans.control_request_id,
        feeder_id="f1",
        interval_start=ans.interval_start.astimezone(dt.UTC),
        idempotency_key=key,
        request_sha256="0" * 64,
        config_version=1,
        decision_source=ans.diagnostics.decision_source,
        response_json=ans.model_dump_json(),
        created_at=ans.created_at,
    )


def test_control_requests_by_key_by_hour_and_latest(session):
    _feeders(session, "f1")
    store = ControlRequestStore(session)
    assert store.latest("f1") is None
    store.add(_row(answer(8, control_request_id="r8"), "k8"))
    store.add(_row(answer(9, control_request_id="r9"), None))
    session.commit()
    assert store.by_key("f1", "k8").control_request_id == "r8"
    assert store.by_key("f1", "k9") is None
    assert store.by_hour("f1", at_hour(9).astimezone(dt.UTC)).control_request_id == "r9"
    assert store.latest("f1").control_request_id == "r9"


def test_commands_log_every_step_and_page_by_time(session):
    _feeders(session, "f1")
    ans = answer(8)
    ControlRequestStore(session).add(_row(ans, None))
    steps = command_steps(ans.commands)
    assert [(c.group_kind, c.group_id) for c in steps[::6]] == [
        ("ewh", "ewh-a"),
        ("ewh", "ewh-b"),
        ("pv", "pv-r"),
        ("pv", "pv-g"),
    ]
    assert [c.step for c in steps] == list(range(6)) * 4
    assert [c.ewh_on for c in steps[:6]] == ans.commands.ewh[0].on
    assert [c.pv_setpoint_kw for c in steps[12:18]] == ans.commands.pv[0].setpoint_kw
    store = CommandStore(session)
    start = ans.interval_start.astimezone(dt.UTC)
    store.add(ans, start, steps)
    session.commit()
    rows, total = store.page("f1", None, None, 10, 0)
    assert total == 24
    records = [command_record(r) for r in rows]
    # by step start, then group kind and id
    assert [(r.group_kind, r.group_id) for r in records[:4]] == [
        ("ewh", "ewh-a"),
        ("ewh", "ewh-b"),
        ("pv", "pv-g"),
        ("pv", "pv-r"),
    ]
    assert records[4].interval_period.start == start + dt.timedelta(minutes=10)
    assert {r.decision_source for r in records} == {"safe_rule"}
    rows, total = store.page("f1", start + dt.timedelta(minutes=50), None, 1, 0)
    assert total == 4 and [r.group_id for r in rows] == ["ewh-a"]
    rows, total = store.page("f1", None, start + dt.timedelta(minutes=10), 10, 0)
    assert total == 4
