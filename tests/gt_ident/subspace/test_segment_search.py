"""Segment search over a long record with gaps (sections 4.4 and 4.6)."""
from __future__ import annotations


import numpy as np
import pytest

from ssi_fixtures import example_451, two_sine_segments  # noqa: E402

from gt_ident.subspace.hankel import min_samples  # noqa: E402
from gt_ident.subspace.search import search_segments  # noqa: E402
from gt_ident.subspace.segments import identify_segments  # noqa: E402
from gt_ident.subspace.invariants import compare_systems, simulate  # noqa: E402


def _archive():
    """Pieces: steady (constant input), too short, sine pair A, steady again, sine pair B; gaps between."""
    true = example_451()
    segs, _ = two_sine_segments()
    (ua, ya), (ub, yb) = segs
    steady = np.full((300, 1), 0.7)
    ys = simulate(true, steady, [7.0, 3.5])
    short_u = np.random.default_rng(0).standard_normal((15, 1))
    pieces = [(steady, ys), (short_u, simulate(true, short_u)), (ua, ya), (steady, ys), (ub, yb)]
    u = np.vstack([p[0] for p in pieces])
    y = np.vstack([p[1] for p in pieces])
    idx, t0 = [], 0
    for p in pieces:
        idx.append(t0 + np.arange(p[0].shape[0]))
        t0 += p[0].shape[0] + 37                      # a gap after every piece
    return u, y, np.concatenate(idx)


def test_search_finds_the_two_informative_segments():
    u, y, idx = _archive()
    res = search_segments(u, y, order=2, rows=3, index=idx)
    assert res.passed
    assert res.min_length == min_samples(6, 2, 1)
    starts = sorted(s.start for s in res.segments)
    assert starts == [315, 765]                       # rows of sine pair A and B in the record
    by_start = {c.start: c for c in res.candidates}
    assert "too short" in by_start[300].reason and not by_start[300].used
    assert by_start[0].rank_u == 1 and not by_start[0].used
    assert by_start[315].used and by_start[765].used and by_start[315].rank_u == 4
    assert "identifiable" in res.summary()
    model = identify_segments(list(res.segments), rows=3)
    assert compare_systems(model.sys, example_451()).markov_max_abs < 1e-8


def test_search_reports_failure_when_data_are_not_enough():
    u, y, idx = _archive()
    res = search_segments(u[:765], y[:765], order=2, rows=3, index=idx[:765])   # without sine pair B
    assert not res.passed
    assert res.test is not None and res.test.rank_u < 6
    assert "NOT identifiable" in res.summary()
    with pytest.raises(ValueError, match="min_length"):
        search_segments(u, y, order=2, rows=3, index=idx, min_length=3)
