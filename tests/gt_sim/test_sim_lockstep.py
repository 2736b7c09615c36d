"""gt_sim.lockstep and gt_sim.timeline: the handshake's counters and pace, the peers the start waits for, and the
published index and time across scenario restarts (no ROS)."""
from __future__ import annotations

import math

import pytest

from gt_sim.lockstep import (LATENCY_KEEP, LockstepBook, due_in, missing_peers, percentile_ms, ramp_toward_zero,
                             readers_needed)
from gt_sim.timeline import Timeline


def test_the_partner_is_lost_after_max_timeouts_in_a_row_and_an_answer_resets_the_count():
    book = LockstepBook()
    assert [book.timed_out(3) for _ in range(2)] == [False, False]
    book.answered(0.01)
    assert book.in_a_row == 0
    assert [book.timed_out(3) for _ in range(3)] == [False, False, True]
    assert (book.timeouts, book.partner_lost, book.in_a_row) == (5, 1, 3)
    assert book.lost_reason(41) == "lockstep partner lost after 3 step timeouts at sample 41: free-running until it answers"
    book.rejoined()
    assert (book.in_a_row, book.partner_back) == (0, 1)


def test_new_timeouts_counts_since_the_last_report():
    book = LockstepBook()
    book.timed_out(10)
    book.timed_out(10)
    assert book.new_timeouts() == 2
    assert book.new_timeouts() == 0
    book.timed_out(10)
    assert book.new_timeouts() == 1 and book.timeouts == 3


def test_free_rtf_is_the_parameter_or_the_median_lockstep_pace():
    book = LockstepBook()
    assert book.free_rtf(0.0, 0.1) == 0.0        # no lockstep step yet: as fast as possible
    assert book.free_rtf(2.5, 0.1) == 2.5
    for wall in (0.01, 0.002, 0.004):
        book.stepped(wall)
    assert book.free_rtf(0.0, 0.1) == pytest.approx(0.1 / 0.004)
    for _ in range(4):
        book.stepped(0.0)
    assert book.free_rtf(0.0, 0.1) == pytest.approx(0.1 / 1e-6)   # a zero step is bounded


def test_latencies_are_bounded_and_their_percentiles_in_ms():
    book = LockstepBook()
    for i in range(LATENCY_KEEP + 10):
        book.answered(i * 1e-6)
    assert len(book.latencies) == LATENCY_KEEP and book.latencies[0] == pytest.approx(10e-6)
    assert percentile_ms([0.001, 0.003, 0.002, 0.010], 0.5) == 3.0
    assert percentile_ms([0.001, 0.003, 0.002, 0.010], 0.99) == 10.0
    assert percentile_ms([0.0012344], 0.5) == 1.234
    assert math.isnan(percentile_ms([], 0.5))


def test_a_held_command_ramps_to_zero_without_overshoot():
    assert ramp_toward_zero((10.0, -3.0), (5.0, 4.0), 0.1) == pytest.approx((9.5, -2.6))
    assert ramp_toward_zero((0.2, -0.1), (5.0, 4.0), 0.1) == (0.0, -0.0)
    assert ramp_toward_zero((0.0, 0.0), (5.0, 4.0), 0.1) == (0.0, 0.0)


def test_due_in_counts_from_the_pace():
    assert due_in((100.0, 10.0), 12.0, 2.0, 100.5) == pytest.approx(0.5)    # 2 sim s at 2x = 1 wall s
    assert due_in((100.0, 10.0), 12.0, 2.0, 102.0) == pytest.approx(-1.0)   # overdue
    assert due_in((100.0, 10.0), 12.0, 0.0, 100.5) == 0.0                   # as fast as possible


def test_the_start_waits_for_the_readers_and_in_lockstep_the_controller():
    assert readers_needed(False, 0, 1, 2) == (0, 1, 2)
    assert readers_needed(True, 0, 1, 2) == (1, 1, 2)
    assert readers_needed(True, 3, 0, 0) == (3, 0, 0)
    readers = [("/gt/signals", 0, 1), ("/gt/excitation", 2, 1), ("/gt/truth", 0, 1)]
    assert missing_peers(readers, "/gt/outer_loop", None) == ["/gt/signals: 0 of 1 readers", "/gt/truth: 0 of 1 readers"]
    assert missing_peers([], "/gt/outer_loop", 0) == ["/gt/outer_loop: no controller (lockstep)"]
    assert missing_peers([("/gt/signals", 1, 1)], "/gt/outer_loop", 1) == []


def test_the_timeline_is_continuous_across_restarts_with_one_index_skipped():
    tl = Timeline()
    assert [tl.sample(t) for t in (0.1, 0.2)] == [(0, 0.1), (1, 0.2)]
    tl.restart(0.1)
    k, t = tl.sample(0.1)                      # the new simulator's first sample
    assert k == 3 and t == pytest.approx(0.4)  # index 2 skipped; time goes on one period after 0.2
    assert tl.sample(0.2) == (4, pytest.approx(0.5))
    assert tl.next_index == 5 and tl.last == pytest.approx(0.5)
