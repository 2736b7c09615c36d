"""Rank tests of Theorem 1, (4.41)-(4.42)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from ssi_fixtures import example_451, two_sine_segments  # noqa: E402

from gt_ident.subspace.hankel import block_hankel, segment_layout  # noqa: E402
from gt_ident.subspace.identifiability import (numerical_rank, rank_test, singular_values_from_gram,  # noqa: E402
                                      singular_values_from_r)
from gt_ident.subspace.ssi import merge_subspace_stats, subspace_rank_test, subspace_stats  # noqa: E402
from gt_ident.subspace.invariants import simulate  # noqa: E402


def test_numerical_rank_and_tolerance():
    sv = np.array([10.0, 1.0, 1e-5, 1e-9])
    assert numerical_rank(sv) == 3               # 1e-9 < 1e-7 * 10
    assert numerical_rank(sv, rtol=1e-3) == 2
    assert numerical_rank(np.zeros(3)) == 0
    t = rank_test(np.array([1.0, 0.5, 0.1]), np.array([1.0, 0.9, 0.5, 0.2, 1e-12]), n_u=1, window=3, n=1)
    assert t.passes_u and t.passes_w and t.rank_w == 4 and t.need_w == 4
    t = rank_test(np.array([1.0, 0.5, 0.1]), np.array([1.0, 0.9, 0.5, 1e-12, 1e-12]), n_u=1, window=3, n=1)
    assert t.passes_u and not t.passes_w and "4.42" in t.reason()
    t = rank_test(np.array([1.0, 1e-12, 0.0]), np.array([1.0, 0.9]), n_u=1, window=3, n=None)
    assert not t.passes_u and t.passes_w is None and "4.41" in t.reason()
    with pytest.raises(ValueError, match="L > n"):
        rank_test(np.ones(3), np.ones(5), n_u=1, window=3, n=3)


def test_singular_values_from_gram_and_r_match_svd():
    rng = np.random.default_rng(0)
    h = rng.standard_normal((6, 50))
    sv = np.linalg.svd(h, compute_uv=False)
    np.testing.assert_allclose(singular_values_from_gram(h @ h.T), sv, rtol=1e-10)
    r = np.linalg.qr(h.T, mode="r")
    np.testing.assert_allclose(singular_values_from_r(r), sv, rtol=1e-12)


def test_rank_of_concatenation_grows_with_segments_451():
    segs, _ = two_sine_segments()
    rows = 3
    stats = []
    for u, y in segs:
        z = np.hstack([u, y])
        st, ln = segment_layout([z.shape[0]])
        stats.append(subspace_stats(z, st, ln, rows, 1, exact=True))
        t = subspace_rank_test(stats[-1], 2)
        # directly: rank of the input Hankel over the 2*rows window is 4 (two sinusoids)
        assert t.rank_u == np.linalg.matrix_rank(block_hankel(u, 2 * rows)) == 4
        assert t.rank_w == 6 and not t.passes
    both = subspace_rank_test(merge_subspace_stats(stats), 2)
    assert both.rank_u == 6 and both.rank_w == 8 and both.passes
    # Gram route sees the same ranks with the default tolerance
    gram = subspace_rank_test(merge_subspace_stats([subspace_stats(np.hstack(s), [0], [150], rows, 1)
                                                    for s in segs]), 2)
    assert (gram.rank_u, gram.rank_w) == (6, 8)


def test_constant_and_step_inputs():
    true = example_451()
    c = np.full((200, 1), 1.5)
    z = np.hstack([c, simulate(true, c)])
    t = subspace_rank_test(subspace_stats(z, [0], [200], 3, 1, exact=True), 2)
    assert t.rank_u == 1 and not t.passes_u
    step = np.r_[np.zeros(100), np.ones(100)][:, None]
    z = np.hstack([step, simulate(true, step)])
    t = subspace_rank_test(subspace_stats(z, [0], [200], 3, 1, exact=True), 2)
    assert t.rank_u == 6 and t.passes_u           # one step excites every direction of a 6-sample window
