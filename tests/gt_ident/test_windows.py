"""WindowBuffer: joining keyed streams, contiguous windows, gaps and bad rows."""
import numpy as np
import pytest

from gt_ident.windows import Interruption, WindowBuffer


def feed(buf, idx, a, b, order="ab"):
    out = []
    for k, x, y in zip(idx, a, b):
        if order == "ab":
            out += buf.add_primary(k, [x]) + buf.add_secondary(k, [y])
        else:
            out += buf.add_secondary(k, [y]) + buf.add_primary(k, [x])
    return out


def test_windows_are_contiguous_with_hop_and_aligned_columns():
    buf = WindowBuffer(["y"], ["r"], length=10, hop=4)
    idx = np.arange(100, 130)
    wins = feed(buf, idx, idx * 1.0, -idx * 1.0, order="ba")
    assert [w.start for w in wins] == [100, 104, 108, 112, 116, 120]
    for w in wins:
        np.testing.assert_array_equal(w["y"], np.arange(w.start, w.end + 1))
        np.testing.assert_array_equal(w["r"], -np.arange(w.start, w.end + 1))


def test_gap_restarts_segment_and_no_window_spans_it():
    buf = WindowBuffer(["y"], ["r"], length=8, hop=8)
    idx = list(range(0, 12)) + list(range(15, 40))
    wins = feed(buf, idx, idx, idx)
    for w in wins:
        assert np.all(np.diff(w["y"]) == 1.0), "window spans a gap"
    assert [w.start for w in wins] == [0, 15, 23, 31]
    assert buf.stats.gaps == 1


def test_nonfinite_row_breaks_segment_and_is_counted():
    buf = WindowBuffer(["y"], ["r"], length=5, hop=5)
    vals = [float(i) for i in range(20)]
    vals[7] = float("nan")
    wins = feed(buf, range(20), vals, vals)
    assert all(np.all(np.isfinite(w.data)) for w in wins)
    assert [w.start for w in wins] == [0, 8, 13]
    assert buf.stats.rejected_nonfinite == 1


def test_index_going_back_is_a_restart():
    buf = WindowBuffer(["y"], ["r"], length=4, hop=4)
    feed(buf, range(10, 16), range(6), range(6))
    wins = feed(buf, range(0, 8), range(8), range(8))
    assert buf.stats.restarts == 1
    assert [w.start for w in wins] == [0, 4]


def test_unmatched_rows_are_bounded():
    buf = WindowBuffer(["y"], ["r"], length=4, hop=1, max_pending=10)
    for k in range(50):
        buf.add_primary(k, [1.0])
    assert buf.stats.unmatched_dropped == 40
    assert buf.stats.rows == 0


def test_bad_parameters_refused():
    with pytest.raises(ValueError):
        WindowBuffer(["y"], ["r"], length=1, hop=1)
    with pytest.raises(ValueError):
        WindowBuffer(["y"], ["y"], length=4, hop=1)


def test_split_starts_a_new_window_without_losing_pending_rows():
    buf = WindowBuffer(["y"], ["r"], length=4, hop=4)
    wins = feed(buf, range(0, 6), range(6), range(6))
    buf.add_primary(6, [6.0])          # signals of sample 6 arrive first
    buf.split()                         # then the experiment flag changes
    wins += buf.add_secondary(6, [6.0])
    wins += feed(buf, range(7, 10), range(7, 10), range(7, 10))
    assert [w.start for w in wins] == [0, 6]


def test_a_gap_is_one_interruption_naming_the_missing_indices_and_the_window_it_spoils():
    buf = WindowBuffer(["y"], ["r"], length=8, hop=8)
    idx = list(range(0, 12)) + list(range(15, 20))
    feed(buf, idx, idx, idx)
    got = buf.interruptions()
    # the segment 8..11 (4 rows after the window 0..7) would have gone on into the gap 12..14
    assert got == [Interruption("gap", 12, 14, 8)]
    assert buf.interruptions() == []                      # handed out once


def test_a_run_of_bad_rows_is_one_interruption_per_window_it_spoils_not_one_per_row():
    buf = WindowBuffer(["y", "p"], ["r"], length=5, hop=2)
    n = 30
    y = [float(i) for i in range(n)]
    p = [np.nan if 6 <= i < 18 else 1.0 for i in range(n)]      # 12 bad rows
    for k in range(n):
        buf.add_primary(k, [y[k], p[k]])
        buf.add_secondary(k, [0.0])
    got = buf.interruptions()
    # at the run's first row, 5 and 10 rows into it; the first window starts after the 4 rows before it
    assert got == [Interruption("nonfinite", 6, 6, 2, ("p",)), Interruption("nonfinite", 11, 11, 11, ("p",)),
                   Interruption("nonfinite", 16, 16, 16, ("p",))]
    assert buf.stats.rejected_nonfinite == 12


def test_a_bad_row_then_a_gap_then_a_restart():
    buf = WindowBuffer(["y"], ["r"], length=4, hop=4)
    for k, v in [(0, 0.0), (1, 1.0), (2, np.inf), (3, 3.0), (7, 7.0), (2, 2.0), (3, 3.0)]:
        buf.add_primary(k, [v])
        buf.add_secondary(k, [0.0])
    assert buf.interruptions() == [Interruption("nonfinite", 2, 2, 0, ("y",)), Interruption("gap", 4, 6, 3)]
    assert buf.stats.restarts == 1                        # the step back is a new stream, no interruption
