"""The year of a study on a feeder: user files with their digests, and years kept for worker processes."""

from __future__ import annotations

import numpy as np
import pandapower.networks as pn
import pytest

from plant_sim.errors import DataValidationError
from plant_sim.grid.feeder_io import from_pandapower
from plant_sim.inputs import feeder_year
from plant_sim.inputs.feeder_year import YEAR_CACHE_ENV, UserFiles, year_on_feeder


def test_user_files_carry_their_digests_and_round_trip(tmp_path):
    for name in ("load.csv", "pv.csv", "price.csv"):
        (tmp_path / name).write_text(name)
    files = UserFiles.of(tmp_path / "load.csv", tmp_path / "pv.csv", tmp_path / "price.csv")
    assert UserFiles.from_text(files.to_text()) == files
    assert UserFiles.from_description(files.describe()) == files
    (tmp_path / "pv.csv").write_text("changed")
    again = UserFiles.of(tmp_path / "load.csv", tmp_path / "pv.csv", tmp_path / "price.csv")
    assert again.sha256[1] != files.sha256[1] and again.sha256[0] == files.sha256[0]
    with pytest.raises(DataValidationError, match=r"nope.csv: no such file \(the hot water file\)"):
        UserFiles.of(
            tmp_path / "load.csv", tmp_path / "pv.csv", tmp_path / "price.csv", tmp_path / "nope.csv"
        )


def test_a_worker_loads_the_year_the_main_process_kept(tmp_path, monkeypatch):
    """With the year folder set, the first process builds and writes the mapped year; another process (here:
    the in-memory caches cleared) reads it back equal and read-only instead of building it."""
    monkeypatch.setenv(YEAR_CACHE_ENV, str(tmp_path))
    feeder = from_pandapower(pn.create_kerber_landnetz_kabel_1())
    feeder_year._mapped_year.cache_clear()
    built = year_on_feeder(feeder, pv_minute_model="interpolated")
    assert len(list(tmp_path.glob("*.pickle"))) == 1
    feeder_year._mapped_year.cache_clear()
    from plant_sim.inputs import reference_data

    calls = []
    monkeypatch.setattr(reference_data, "load_reference_year", lambda **kw: calls.append(kw))
    loaded = year_on_feeder(feeder, pv_minute_model="interpolated")
    assert calls == []  # not built again
    assert np.array_equal(loaded.p_load_kw, built.p_load_kw)
    assert np.array_equal(loaded.pv_bus_p_kw_per_kwp, built.pv_bus_p_kw_per_kwp)
    assert loaded.gap_report == built.gap_report and loaded.bus_households == built.bus_households
    assert not loaded.p_load_kw.flags.writeable
    feeder_year._mapped_year.cache_clear()


def test_a_file_changed_after_its_digest_is_refused(tmp_path):
    for name in ("load.csv", "pv.csv", "price.csv"):
        (tmp_path / name).write_text(name)
    files = UserFiles.of(tmp_path / "load.csv", tmp_path / "pv.csv", tmp_path / "price.csv")
    files.check_unchanged()
    (tmp_path / "price.csv").write_text("other prices")
    with pytest.raises(DataValidationError, match=r"price.csv: changed since the study started"):
        files.check_unchanged()


def test_the_cache_key_of_a_task_on_user_files_is_their_content_not_their_path():
    from plant_sim.reproduce.scenarios import make_task, task_key

    a = UserFiles("/a/load.csv", "/a/pv.csv", "/a/price.csv", None, ("1", "2", "3"))
    b = UserFiles("/b/l.parquet", "/b/p.parquet", "/b/c.csv", None, ("1", "2", "3"))
    c = UserFiles("/a/load.csv", "/a/pv.csv", "/a/price.csv", None, ("1", "2", "4"))
    key = {
        f: task_key(make_task("loop", ((0, 1),), data=f.to_text(), mode="perfect"), "v") for f in (a, b, c)
    }
    assert key[a] == key[b] != key[c]
