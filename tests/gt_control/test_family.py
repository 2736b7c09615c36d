"""The plant family the node designs on: one plant per load bin of the unit, at the design period; plants
outside the operating range or at another period are refused with the reason."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from gt_control.family import PlantFamily
from gt_control.errors import PlantRecordError
from gt_control.plant_io import load_family, save_family
from gt_unit.topics import resolve_profile

FAMILY = Path(__file__).resolve().parent / "data" / "live_family_demo6.json"


@pytest.fixture(scope="module")
def records():
    return load_family(FAMILY)


@pytest.fixture
def family():
    return PlantFamily(resolve_profile("gt_sim"), 0.1)


def test_one_plant_per_bin_a_newer_one_replaces_it(family, records):
    r = records[3]                                   # identified at load 0.6004
    assert family.is_new(r.load_fraction) and family.bin(r.load_fraction) == 0.6
    family.keep(r)
    assert not family.is_new(0.58) and family.is_new(0.7)
    newer = replace(r, load_fraction=0.62)
    family.keep(newer)
    assert len(family) == 1 and family.records() == [newer]


def test_outside_the_operating_range_is_refused(family, records):
    with pytest.raises(PlantRecordError) as exc:
        family.keep(replace(records[0], load_fraction=0.95))
    assert str(exc.value) == "load 0.950 outside the unit's operating range [0.4, 0.9]"
    with pytest.raises(PlantRecordError, match="load 0.300 outside"):
        family.is_new(0.3)
    assert len(family) == 0


def test_another_sample_period_is_refused_first(family, records):
    with pytest.raises(PlantRecordError) as exc:
        family.keep(replace(records[0], dt=0.2, load_fraction=0.95))
    assert str(exc.value) == ("plant at load 0.950 has dt 0.2 s, the outer loop is designed at 0.1 s "
                              "(outer_loop_period_s)")
    assert len(family) == 0


def test_a_model_file_fills_every_bin(family, records):
    family.load(FAMILY)
    assert len(family) == 6
    assert [r.load_fraction for r in family.records()] == [r.load_fraction for r in records]


def test_a_model_file_refused_keeps_the_plants_before_the_refused_one(family, records, tmp_path):
    path = tmp_path / "family.json"
    save_family(path, [records[0], replace(records[1], dt=0.25)])
    with pytest.raises(PlantRecordError, match="has dt 0.25 s"):
        family.load(path)
    assert family.records() == [records[0]]
    with pytest.raises(PlantRecordError, match="not a plant family file"):
        family.load(tmp_path / "missing.json")
