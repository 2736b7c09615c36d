"""A window a gap or a bad value spoils is INVALID with the reason: the stream's interruptions as verdicts
(`ChapterThreeStream.interruptions`), their dates from the signal stamps, and the words of each kind."""
from __future__ import annotations

import math

import pytest

from gt_ident.online.monitor import MonitorSettings, MonitorUnit, ValveMonitor
from gt_ident.online.pipeline import Verdict
from gt_ident.online.streams import ChapterThreeStream, interruption_reason, readers
from gt_ident.windows import Interruption
from gt_interfaces.msg import Excitation, TurbineSignals
from gt_unit.profile import load_profile, shipped_profile_path
from gt_unit.topics import EXCITATION_TOPIC

T0, DT = 1_800_000_000.0, 0.1
PLANT = frozenset({"speed", "speed_ref", "fuel_command"})


@pytest.fixture(scope="module")
def prof():
    return load_profile(shipped_profile_path())


def stream_of(prof, plant_roles=PLANT, length=20, hop=10):
    rd = readers(prof, lambda t: Excitation() if t == EXCITATION_TOPIC else TurbineSignals(), lambda n: f"/gt/{n}")
    assert rd.excitation, "gt_sim logs its excitation: the rows are joined with it"
    return ChapterThreeStream(rd, length, hop, plant_roles), len(rd.excitation)


def feed(stream, n_exc, ks, bad=None):
    """Samples ``ks`` with their excitation and outer-loop commands; ``bad[k]`` the column to make NaN."""
    wins = []
    for k in ks:
        row = [100.0, 100.0, 40.0 + 0.01 * k, 0.8]
        if bad and k in bad:
            row[bad[k]] = math.nan
        wins += stream.signals(k, row, T0 + k * DT, DT)
        wins += stream.excitation(k, [0.0] * n_exc)
        wins += stream.command(k, 0.0, False, 0.0)
    return wins


def test_a_bad_plant_value_a_missing_one_and_a_gap_each_make_one_invalid_window(prof):
    stream, n_exc = stream_of(prof)
    feed(stream, n_exc, range(0, 35), bad={25: 0})                 # speed Bad at the plant at sample 25
    feed(stream, n_exc, range(35, 60), bad={40: 3, 41: 3})         # load_fraction (not read from it) NaN twice
    wins = feed(stream, n_exc, range(63, 100))                     # 60..62 never arrive
    got = stream.interruptions()
    assert [(r.verdict, r.start, r.end) for r in got] == [
        (Verdict.INVALID, 10, 25),        # after the window 0..19 the cadence's next is 10..29
        (Verdict.INVALID, 26, 40),        # a new segment from 26: its first window 26..45 held it
        (Verdict.INVALID, 42, 62)]        # from 42: its first window 42..61 would have run into the gap
    assert got[0].reason == ("bad quality from the plant at 2027-01-15T08:00:02.500+00:00: speed (sample 25); "
                             "a window holding it is not fitted")
    assert got[1].reason.startswith("no finite value at 2027-01-15T08:00:04.000+00:00: load_fraction (sample 40)")
    assert got[2].reason.startswith("gap in the signals at 2027-01-15T08:00:06.000+00:00: samples 60..62 never "
                                    "arrived (3)")
    assert all(r.fit is None and r.health is None for r in got)
    assert stream.interruptions() == []
    # windows still come from the clean stretch after the gap, and none spans what was spoilt
    assert wins and all(w.start >= 63 for w in wins)


def test_a_gap_is_dated_one_period_after_the_sample_before_it_whatever_clock_comes_after(prof):
    """A restarted plant stamps on a new clock: the gap is dated from the stream before it."""
    stream, n_exc = stream_of(prof)
    feed(stream, n_exc, range(0, 30))
    for k in range(40, 45):                     # a new clock, 1000 s on
        stream.signals(k, [100.0, 100.0, 40.0, 0.8], T0 + 1000.0 + k * DT, DT)
        stream.excitation(k, [0.0] * n_exc)
        stream.command(k, 0.0, False, 0.0)
    (r,) = stream.interruptions()
    assert r.reason.startswith("gap in the signals at 2027-01-15T08:00:03.000+00:00: samples 30..39 never arrived")


def test_without_a_plant_every_bad_value_is_a_missing_one(prof):
    stream, n_exc = stream_of(prof, plant_roles=frozenset())
    feed(stream, n_exc, range(0, 10), bad={5: 2})
    (r,) = stream.interruptions()
    assert r.reason.startswith("no finite value at 2027-01-15T08:00:00.500+00:00: fuel_command (sample 5)")


def test_a_reason_without_a_date_and_a_mixed_row():
    i = Interruption("nonfinite", 7, 7, 0, ("n_gp", "load_fraction", "r_e"))
    assert interruption_reason(i, math.nan, PLANT) == (
        "bad quality from the plant: speed; no finite value: load_fraction, speed_excitation (sample 7); "
        "a window holding it is not fitted")


def test_the_monitor_takes_an_invalid_window_without_touching_the_reference(prof):
    stream, n_exc = stream_of(prof)
    feed(stream, n_exc, range(0, 12), bad={3: 1})
    (r,) = stream.interruptions()
    mon = ValveMonitor(MonitorUnit.of(prof), MonitorSettings(tau=0.01))
    j = mon.judge(r, T0)
    assert j.result.verdict is Verdict.INVALID and j.sample is None and not j.baseline_set
    assert mon.last_result is j.result and mon.last_judged is None and mon.baseline is None
    assert j.notes[-1].level == "warn" and "bad quality from the plant" in j.notes[-1].text
