"""gt_plant.sampler.Assembler: sample indices from source timestamps, rows in order, quality, gaps, restarts.

Expected indices are the plant's own sample numbers k the stamps were made from (t_k = E + k * T + jitter),
never numbers read back from the assembler.
"""
from __future__ import annotations

import datetime
import math
import random

import pytest

from gt_plant.errors import PlantError
from gt_plant.sampler import Assembler, Row

T = 0.1                       # 10 Hz
E = 1_700_000_000.0           # a realistic epoch (Unix seconds): stamps are large numbers
GOOD, UNCERTAIN, BAD = 0x00000000, 0x40000000, 0x80000000
BAD_NOT_CONNECTED = 0x808A0000


def _row(a: Assembler, k: int, *, jitter: float = 0.0, **values) -> None:
    a.sample(E + (k + jitter) * T, {r: (v, GOOD) for r, v in values.items()})


def _indices(rows: list[Row]) -> list[int]:
    return [r.sample_index for r in rows]


def test_whole_rows_get_consecutive_indices_their_stamps_and_values():
    a = Assembler(["speed", "t5"], T)
    for k in range(5):
        _row(a, k, speed=1.0 + k, t5=500.0 + 10 * k)
    rows = a.ready()
    assert _indices(rows) == [0, 1, 2, 3, 4]
    assert [r.stamp_s for r in rows] == [E + k * T for k in range(5)]
    assert [dict(r.values) for r in rows] == [{"speed": 1.0 + k, "t5": 500.0 + 10 * k} for k in range(5)]
    assert all(r.good and r.bad == () and r.missing == () for r in rows)
    assert a.ready() == [] and a.pending == 0                       # each row is handed out once
    c = a.counts
    assert (c.rows, c.gaps, c.gap_samples, c.late, c.duplicates, c.restarts) == (5, 0, 0, 0, 0, 0)


def test_a_row_with_one_role_bad_has_nan_there_and_names_it():
    a = Assembler(["speed", "t5", "p2"], T)
    a.sample(E, {"speed": (1.01, GOOD), "t5": (812.5, BAD_NOT_CONNECTED), "p2": (9.5, GOOD)})
    (row,) = a.ready()
    assert row.values["speed"] == 1.01 and row.values["p2"] == 9.5
    assert math.isnan(row.values["t5"])
    assert row.bad == ("t5",) and row.missing == () and not row.good
    assert row.reasons == {"t5": "Bad (0x808A0000)"}
    assert (a.counts.bad_rows, a.counts.incomplete_rows) == (1, 0)


def test_uncertain_is_bad_or_used_as_the_policy_says():
    strict, lenient = Assembler(["speed", "t5"], T, uncertain="bad"), Assembler(["speed", "t5"], T, uncertain="good")
    for a in (strict, lenient):
        a.sample(E, {"speed": (1.02, UNCERTAIN), "t5": (800.0, GOOD)})
    (s,), (g,) = strict.ready(), lenient.ready()
    assert math.isnan(s.values["speed"]) and s.bad == ("speed",) and s.uncertain == ()
    assert s.reasons == {"speed": "Uncertain (0x40000000)"}
    assert g.values["speed"] == 1.02 and g.bad == () and g.uncertain == ("speed",) and g.good


@pytest.mark.parametrize("value, reason", [
    (math.nan, "value nan is not finite"), (math.inf, "value inf is not finite"),
    (-math.inf, "value -inf is not finite"), ("1.0", "value of type str is not a number"),
    (None, "value of type NoneType is not a number"),
])
def test_a_good_status_with_an_unusable_value_is_bad(value, reason):
    a = Assembler(["speed"], T)
    a.sample(E, {"speed": (value, GOOD)})
    (row,) = a.ready()
    assert math.isnan(row.values["speed"]) and row.bad == ("speed",) and row.reasons == {"speed": reason}


def test_an_unreadable_status_is_bad_not_good():
    a = Assembler(["speed"], T)
    a.sample(E, {"speed": (1.0, -3)})
    (row,) = a.ready()
    assert row.bad == ("speed",) and row.reasons["speed"] == "unreadable status code -3"


def test_booleans_and_ints_are_numbers():
    a = Assembler(["excitation_active", "speed"], T)
    a.sample(E, {"excitation_active": (True, GOOD), "speed": (3, GOOD)})
    (row,) = a.ready()
    assert dict(row.values) == {"excitation_active": 1.0, "speed": 3.0} and row.good


def test_a_role_absent_from_a_whole_row_is_missing():
    a = Assembler(["speed", "t5"], T)
    a.sample(E, {"speed": (1.0, GOOD)})
    (row,) = a.ready()
    assert row.missing == ("t5",) and row.bad == () and math.isnan(row.values["t5"])
    assert a.counts.incomplete_rows == 1


def test_a_gap_of_fifty_samples_jumps_the_index_by_51_and_fills_nothing():
    a = Assembler(["speed"], T)
    present = [*range(10), *range(60, 65)]          # samples 10..59 (50 of them) never arrive
    for k in present:
        _row(a, k, speed=float(k))
    rows = a.ready()
    assert _indices(rows) == present
    assert rows[10].sample_index - rows[9].sample_index == 51
    assert [r.values["speed"] for r in rows] == [float(k) for k in present]     # nothing repeated
    c = a.counts
    assert (c.rows, c.gaps, c.gap_samples) == (15, 1, 50)


def test_whole_rows_jittered_by_30_percent_land_on_their_own_index_across_a_gap():
    rng = random.Random(7)
    jitter = [0.3, -0.3, *(rng.uniform(-0.3, 0.3) for _ in range(2, 130))]   # the first stamp as late as allowed
    present = [*range(40), *range(90, 130)]
    a = Assembler(["speed"], T)
    for k in present:
        _row(a, k, jitter=jitter[k], speed=float(k))
    rows = a.ready()
    assert _indices(rows) == present
    assert [r.stamp_s for r in rows] == [E + (k + jitter[k]) * T for k in present]
    assert (a.counts.gaps, a.counts.gap_samples) == (1, 50)


def test_updates_jittered_by_30_percent_per_tag_assemble_into_their_rows():
    rng = random.Random(11)
    roles = ["speed", "t5", "p2"]
    a = Assembler(roles, T, lateness_samples=1)
    rows: list[Row] = []
    for k in range(200):
        for r in roles:
            jitter = 0.0 if k == 0 else rng.uniform(-0.3, 0.3)
            a.update(r, 100.0 * roles.index(r) + k, E + (k + jitter) * T, GOOD)
        rows += a.ready()
    assert _indices(rows) == list(range(200))
    assert all(r.good for r in rows)
    assert [r.values["t5"] for r in rows] == [100.0 + k for k in range(200)]
    assert a.counts.duplicates == 0 and a.counts.late == 0


def test_the_phase_is_learnt_so_a_late_first_stamp_does_not_shift_later_indices():
    # The first stamp 0.4 T late, every later one on the grid plus up to +-0.25 T: relative to the first stamp
    # the later ones sit 0.15 .. 0.65 T early, which plain rounding from the first stamp would misplace.
    rng = random.Random(3)
    stamps = {0: E + 0.4 * T, **{k: E + (k + rng.uniform(-0.25, 0.25)) * T for k in range(1, 300)}}
    plain_wrong = sum(1 for k, ts in stamps.items() if round((ts - stamps[0]) / T) != k)
    assert plain_wrong > 10                                # the case is one that needs the phase
    a = Assembler(["speed"], T)
    present = [*range(150), *range(200, 300)]             # with a gap of 50 in the middle
    for k in present:
        a.sample(stamps[k], {"speed": (float(k), GOOD)})
    rows = a.ready()
    assert _indices(rows) == present
    assert [r.values["speed"] for r in rows] == [float(k) for k in present]
    assert a.phase == pytest.approx(-0.4, abs=0.1)


def test_reading_faster_than_the_period_never_runs_the_index_ahead_of_the_stamps():
    a = Assembler(["speed"], T)
    rows: list[Row] = []
    for j in range(200):                                  # rows every half period
        a.sample(E + j * T / 2, {"speed": (float(j), GOOD)})
        rows += a.ready()
    assert rows[-1].sample_index >= 98
    assert all(-1.0 <= r.sample_index - (r.stamp_s - E) / T <= 1.0 + 1e-6 for r in rows)   # one ahead at most
    assert a.counts.late == 200 - len(rows)


def test_updates_wait_for_every_role_and_come_out_in_order():
    a = Assembler(["speed", "t5", "p2"], T, lateness_samples=2)
    for r in ("speed", "t5"):
        a.update(r, 1.0, E, GOOD)                          # row 0 never gets p2
    for r in ("speed", "t5", "p2"):
        a.update(r, 2.0, E + T, GOOD)                      # row 1 is complete ...
    assert a.ready() == []                                 # ... but waits behind row 0, still in time
    for k in (2, 3):
        for r in ("speed", "t5", "p2"):
            a.update(r, 1.0 + k, E + k * T, GOOD)
    rows = a.ready()                                       # index 3 arrived: row 0 is more than 2 behind
    assert _indices(rows) == [0, 1, 2, 3]
    assert rows[0].missing == ("p2",) and all(r.good for r in rows[1:])


def test_a_value_late_within_lateness_joins_its_row():
    a = Assembler(["speed", "t5"], T, lateness_samples=2)
    a.update("speed", 1.0, E, GOOD)
    a.update("speed", 1.1, E + T, GOOD)
    assert a.ready() == []
    a.update("t5", 800.0, E, GOOD)                         # t5 of row 0 after speed of row 1
    assert _indices(a.ready()) == [0]
    a.update("t5", 801.0, E + T, GOOD)
    rows = a.flush()
    assert _indices(rows) == [1]
    assert dict(rows[0].values) == {"speed": 1.1, "t5": 801.0}


def test_a_role_never_seen_is_missing_and_rows_go_out_once_more_than_lateness_behind():
    a = Assembler(["speed", "t5", "lube_oil_pressure"], T, lateness_samples=2)
    released: list[list[int]] = []
    for k in range(6):
        a.update("speed", float(k), E + k * T, GOOD)
        a.update("t5", 800.0 + k, E + k * T, GOOD)
        released.append(_indices(a.ready()))
    # row i goes out when a value for index i + 3 has arrived (more than 2 behind the newest)
    assert released == [[], [], [], [0], [1], [2]]
    rows = a.flush()
    assert _indices(rows) == [3, 4, 5]
    assert all(r.missing == ("lube_oil_pressure",) and math.isnan(r.values["lube_oil_pressure"]) for r in rows)
    assert a.counts.incomplete_rows == 6


def test_lateness_zero_releases_an_incomplete_row_when_the_next_index_arrives():
    a = Assembler(["speed", "t5"], T, lateness_samples=0)
    a.update("speed", 1.0, E, GOOD)
    assert a.ready() == []
    a.update("speed", 1.1, E + T, GOOD)
    (row,) = a.ready()
    assert row.sample_index == 0 and row.missing == ("t5",)


def test_a_row_of_updates_is_stamped_with_its_earliest_source_timestamp():
    a = Assembler(["speed", "t5"], T)
    a.update("t5", 800.0, E + 0.02, GOOD)
    a.update("speed", 1.0, E + 0.01, GOOD)
    (row,) = a.ready()
    assert row.sample_index == 0 and row.stamp_s == E + 0.01


def test_a_value_for_a_released_index_is_late_and_dropped():
    a = Assembler(["speed", "t5"], T, lateness_samples=0)
    a.update("speed", 1.0, E, GOOD)
    a.update("speed", 1.1, E + T, GOOD)
    (row0,) = a.ready()
    a.update("t5", 800.0, E, GOOD)                  # too late for row 0, which went out without it
    a.update("t5", 801.0, E + T, GOOD)
    (row1,) = a.ready()
    assert row0.missing == ("t5",) and row1.good and row1.values["t5"] == 801.0
    assert a.counts.late == 1


def test_duplicate_row_stamps_are_dropped_and_counted():
    a = Assembler(["speed"], T)
    _row(a, 0, speed=1.0)
    _row(a, 1, speed=2.0)
    _row(a, 1, speed=99.0)                          # the same stamp read again: not a new sample
    _row(a, 2, speed=3.0)
    rows = a.ready()
    assert _indices(rows) == [0, 1, 2] and [r.values["speed"] for r in rows] == [1.0, 2.0, 3.0]
    assert a.counts.duplicates == 1 and a.counts.restarts == 0


def test_duplicate_update_stamps_are_dropped_and_a_second_value_in_one_period_replaces_the_first():
    a = Assembler(["speed"], T, lateness_samples=0)
    a.update("speed", 1.0, E, GOOD)
    a.update("speed", 5.0, E, GOOD)                 # same stamp: dropped, the first value stays
    a.update("speed", 2.0, E + 0.3 * T, GOOD)       # changed again within the period: the newer wins
    a.update("speed", 3.0, E + T, GOOD)
    rows = a.ready() + a.flush()
    assert _indices(rows) == [0, 1] and [r.values["speed"] for r in rows] == [2.0, 3.0]
    assert a.counts.duplicates == 2


def test_a_whole_row_is_one_sample_even_when_its_stamp_rounds_onto_the_previous():
    a = Assembler(["speed"], T)
    _row(a, 0, speed=1.0)
    a.sample(E + 0.45 * T, {"speed": (2.0, GOOD)})  # rounds to 0, but it is a later read: index 1
    _row(a, 2, speed=3.0)
    assert _indices(a.ready()) == [0, 1, 2]


def test_row_stamps_going_back_start_a_new_epoch_after_a_one_sample_gap():
    a = Assembler(["speed"], T)
    for k in range(10):
        _row(a, k, speed=float(k))
    restart = E - 50.0                               # the server restarted with its clock 50 s back
    for j in range(5):
        a.sample(restart + j * T, {"speed": (100.0 + j, GOOD)})
    rows = a.ready()
    assert _indices(rows) == [*range(10), *range(11, 16)]
    assert [r.stamp_s for r in rows[10:]] == [restart + j * T for j in range(5)]
    assert [r.values["speed"] for r in rows[10:]] == [100.0 + j for j in range(5)]
    assert a.epoch_s == restart
    c = a.counts
    assert (c.restarts, c.gaps, c.gap_samples, c.late) == (1, 1, 1, 0)


def test_a_small_step_back_is_a_restart_too_not_a_silent_overlap():
    a = Assembler(["speed"], T)
    for k in range(5):
        _row(a, k, speed=float(k))
    for j in range(3):                               # back by two samples: 2, 3, 4 again
        _row(a, 2 + j, speed=10.0 + j)
    assert _indices(a.ready()) == [0, 1, 2, 3, 4, 6, 7, 8]
    assert a.counts.restarts == 1


def test_an_update_going_back_closes_the_pending_rows_and_continues_after_a_gap():
    a = Assembler(["speed", "t5"], T, lateness_samples=5)
    a.update("speed", 1.0, E, GOOD)
    a.update("t5", 800.0, E, GOOD)
    a.update("speed", 1.1, E + T, GOOD)              # row 1 waits for t5 ...
    restart = E + 1000.0 * T - 3600.0
    a.update("speed", 2.0, restart, GOOD)            # ... when speed's clock goes back an hour
    a.update("t5", 900.0, restart + 0.01, GOOD)
    rows = a.ready()
    assert _indices(rows) == [0, 1, 3]
    assert rows[1].missing == ("t5",) and rows[1].values["speed"] == 1.1
    assert dict(rows[2].values) == {"speed": 2.0, "t5": 900.0} and rows[2].stamp_s == restart
    assert (a.counts.restarts, a.counts.gap_samples) == (1, 1)


def test_values_without_a_usable_stamp_are_counted_and_dropped():
    a = Assembler(["speed"], T)
    a.update("speed", 1.0, None, GOOD)
    a.update("speed", 1.0, math.nan, GOOD)
    a.sample(math.inf, {"speed": (1.0, GOOD)})
    assert a.ready() == [] and a.epoch_s is None and a.counts.unstamped == 3
    _row(a, 0, speed=2.0)
    assert _indices(a.ready()) == [0]


def test_rows_are_frozen():
    a = Assembler(["speed"], T)
    _row(a, 0, speed=1.0)
    (row,) = a.ready()
    with pytest.raises(TypeError):
        row.values["speed"] = 2.0                    # type: ignore[index]
    with pytest.raises(AttributeError):
        row.sample_index = 3                         # type: ignore[misc]


@pytest.mark.parametrize("kwargs, match", [
    ({"roles": []}, "at least one"), ({"roles": "speed"}, "sequence of role names"),
    ({"roles": ["speed", ""]}, "non-empty strings"), ({"roles": ["speed", "t5", "speed"]}, r"repeat: \['speed'\]"),
    ({"sample_period_s": 0.0}, "sample_period_s"), ({"sample_period_s": -0.1}, "sample_period_s"),
    ({"sample_period_s": math.nan}, "sample_period_s"), ({"sample_period_s": True}, "sample_period_s"),
    ({"uncertain": "maybe"}, "uncertain must be one of"), ({"lateness_samples": -1}, "lateness_samples"),
    ({"lateness_samples": 1.5}, "lateness_samples"),
])
def test_settings_that_cannot_work_are_refused(kwargs, match):
    args = {"roles": ["speed", "t5"], "sample_period_s": T} | kwargs
    with pytest.raises(PlantError, match=match):
        Assembler(**args)


def test_unknown_roles_and_stamps_that_are_not_seconds_are_clear_errors():
    a = Assembler(["speed", "t5"], T)
    with pytest.raises(PlantError, match="unknown role 'n_gp'"):
        a.update("n_gp", 1.0, E, GOOD)
    with pytest.raises(PlantError, match=r"unknown role\(s\) \['n_gp'\]"):
        a.sample(E, {"speed": (1.0, GOOD), "n_gp": (1.0, GOOD)})
    with pytest.raises(PlantError, match="seconds"):
        a.update("speed", 1.0, datetime.datetime(2024, 1, 1), GOOD)
    with pytest.raises(PlantError, match="seconds"):
        a.sample("1700000000", {"speed": (1.0, GOOD)})
    assert a.pending == 0 and a.epoch_s is None
