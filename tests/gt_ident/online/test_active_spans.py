"""`online.outer.ActiveSpans`: where the outer loop was ACTIVE, from commands arriving in any order."""
from __future__ import annotations

import pytest

from gt_ident.online.outer import ActiveSpans


def test_spans_join_small_gaps_and_answer_overlaps():
    s = ActiveSpans(join_gap=5)
    for k in list(range(100, 200)) + [203] + list(range(500, 510)):
        s.add(k)
    assert s.overlaps(0, 99) is None
    assert s.overlaps(0, 100) == (100, 203)          # a lost command (200..202) does not split the span
    assert s.overlaps(204, 499) is None
    assert s.overlaps(505, 505) == (500, 509)
    assert s.overlaps(510, 10_000) is None


def test_out_of_order_commands_and_bounded_memory():
    s = ActiveSpans(max_spans=3, join_gap=1)
    for k in (50, 10, 30, 11, 49, 70):
        s.add(k)
    assert s.overlaps(10, 11) is None                 # the oldest spans went first (at most 3 kept)
    assert s.overlaps(29, 31) == (30, 30)
    assert s.overlaps(48, 52) == (49, 50)
    assert s.overlaps(70, 70) == (70, 70)
    with pytest.raises(ValueError):
        ActiveSpans(max_spans=0)
