"""The valve-health trend on disk (gt_ident.online.baseline save_trend / load_trend): what a restarted ident
node reads back, and every file it must not trust refused with the reason, never an exception."""
from __future__ import annotations

import json

import numpy as np
import pytest

from gt_ident.online import baseline as bl
from gt_ident.online.prognosis import HealthSample


def _samples(n: int, t0: float = 1.8e9) -> list[HealthSample]:
    v = np.linspace(0.1, 0.9, 9)
    return [HealthSample(t0 + 3600.0 * k, v, 0.001 * k * np.exp(-((v - 0.4) / 0.1) ** 2), np.full(9, 4e-4), 0.02)
            for k in range(n)]


def test_round_trip_in_time_order_and_atomic(tmp_path):
    s = _samples(12)
    s[-1] = HealthSample(s[-1].t, s[-1].v, s[-1].delta_psi, s[-1].std, s[-1].tau, np.full(9, 2e-4))  # + reference std
    path = bl.save_trend(tmp_path / "b.bridges", s[::-1])             # any order in, time order out
    assert path.name == bl.VALVE_TREND and not (path.parent / (bl.VALVE_TREND + ".tmp")).exists()
    back, why = bl.load_trend(tmp_path / "b.bridges")
    assert why == "" and [x.t for x in back] == [x.t for x in s]
    assert all(np.array_equal(a.delta_psi, b.delta_psi) and np.array_equal(a.std, b.std) and a.tau == b.tau
               for a, b in zip(back, s))
    assert back[0].std_ref is None and np.array_equal(back[-1].std_ref, s[-1].std_ref)


def test_absent_file_is_no_trend_and_no_complaint(tmp_path):
    assert bl.load_trend(tmp_path) == ([], "")
    assert bl.load_trend(tmp_path / "missing") == ([], "")


def test_bounded_on_write(tmp_path, monkeypatch):
    monkeypatch.setattr(bl, "MAX_TREND_SAMPLES", 5)
    bl.save_trend(tmp_path, _samples(8))
    back, why = bl.load_trend(tmp_path)
    assert why == "" and len(back) == 5 and back[0].t == _samples(8)[3].t    # the newest kept


@pytest.mark.parametrize("content, says", [
    ("{not json", "Expecting"),
    ('["a list"]', "not a valve-trend file"),
    ('{"format": "other/1", "samples": []}', "not a valve-trend file"),
    ('{"format": "gt-valve-trend/1", "samples": [{"t": 1.0}]}', "'v'"),
    ('{"format": "gt-valve-trend/1", "samples": [{"t": 1.0, "v": [0.2, 0.1], "delta_psi": [0, 0], "std": [1, 1], '
     '"tau": 0.02}]}', "v increasing"),
    ('{"format": "gt-valve-trend/1", "samples": [{"t": "x", "v": [0.1], "delta_psi": [0], "std": [1], '
     '"tau": 0.02}]}', "could not convert"),
    ('{"format": "gt-valve-trend/1", "samples": [3]}', "not subscriptable"),
    ("[" * 100_000 + "]" * 100_000, ""),
])
def test_malformed_files_are_refused_with_the_reason(tmp_path, content, says):
    (tmp_path / bl.VALVE_TREND).write_text(content)
    back, why = bl.load_trend(tmp_path)
    assert back == [] and why.startswith(str(tmp_path / bl.VALVE_TREND)) and says in why


def test_oversized_symlinked_and_too_long_files_are_refused(tmp_path, monkeypatch):
    real = tmp_path / "elsewhere.json"
    bl.save_trend(tmp_path, _samples(3))
    (tmp_path / bl.VALVE_TREND).rename(real)
    (tmp_path / bl.VALVE_TREND).symlink_to(real)
    back, why = bl.load_trend(tmp_path)
    assert back == [] and "not a regular file" in why
    (tmp_path / bl.VALVE_TREND).unlink()
    (tmp_path / bl.VALVE_TREND).mkdir()
    assert "not a regular file" in bl.load_trend(tmp_path)[1]
    (tmp_path / bl.VALVE_TREND).rmdir()
    bl.save_trend(tmp_path, _samples(6))
    monkeypatch.setattr(bl, "MAX_TREND_BYTES", 100)
    back, why = bl.load_trend(tmp_path)
    assert back == [] and "above 100" in why
    monkeypatch.setattr(bl, "MAX_TREND_BYTES", 64 << 20)
    monkeypatch.setattr(bl, "MAX_TREND_SAMPLES", 4)
    back, why = bl.load_trend(tmp_path)
    assert back == [] and "6 windows, above 4" in why
    doc = json.loads((tmp_path / bl.VALVE_TREND).read_text())
    assert doc["format"] == bl.TREND_FORMAT and len(doc["samples"]) == 6
