"""Rank tests of Theorem 1, (4.41)-(4.42)."""
from __future__ import annotations


import numpy as np
import pytest

from ssi_fixtures import example_451, two_sine_segments  # noqa: E402

from gt_ident.subspace.hankel import block_hankel, segment_layout  # noqa: E402
from gt_ident.subspace import window_test  # noqa: E402
from gt_ident.subspace.identifiability import (numerical_rank, rank_test, singular_values_from_gram,  # noqa: E402
                                               singular_values_from_r, theorem1_test)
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


# ---------------------------------------------------------------- Theorem 1 as stated (l block rows, (4.42) "=")
def _segment_451(u: np.ndarray, x0, noise: float = 0.0, rng: np.random.Generator | None = None):
    u = u[:, None]
    y = simulate(example_451(), u, np.asarray(x0, dtype=float))
    if noise:
        assert rng is not None
        y = y + noise * rng.standard_normal(y.shape)
    return u, y


def _explicit_w(segs, ell: int) -> tuple[np.ndarray, np.ndarray]:
    """Ū_l and W̄_l (4.38)-(4.40) built explicitly, column blocks per segment."""
    us = np.hstack([block_hankel(u, ell) for u, _ in segs])
    ys = np.hstack([block_hankel(y, ell) for _, y in segs])
    return us, np.vstack([us, ys])


def test_theorem1_451_at_l3_each_segment_fails_union_passes():
    """4.5.1 (n = 2) at the smallest l the theorem allows, l = 3: one sinusoid per segment (rank U_3 = 2)."""
    t = np.arange(300)
    segs = [_segment_451(np.sin(0.3 * t), [1.0, -0.5]), _segment_451(np.sin(1.1 * t + 0.4), [-2.0, 0.3])]
    for seg in segs:
        res = theorem1_test([seg], n=2, ell=3)
        us, ws = _explicit_w([seg], 3)
        assert res.kind == "theorem1" and res.window == 3
        assert res.rank_u == np.linalg.matrix_rank(us) == 2 and not res.passes_u
        assert res.rank_w == np.linalg.matrix_rank(ws) == 4 and not res.passes
    both = theorem1_test(segs, n=2, ell=3)
    us, ws = _explicit_w(segs, 3)
    assert both.rank_u == np.linalg.matrix_rank(us) == 3
    assert both.rank_w == np.linalg.matrix_rank(ws) == 5 and both.need_w == 5 and both.passes
    assert both.columns == us.shape[1]
    # the algorithm's own window (2l = 6) asks more than the theorem: two sinusoids give rank U_6 = 4 < 6
    win = window_test(segs, n=2, rows=3)
    assert win.kind == "window" and win.rank_u == np.linalg.matrix_rank(block_hankel(segs[0][0], 6)) + 2 == 4
    assert not win.passes_u and "4.41" in win.reason()


def test_theorem1_442_is_an_equality_with_noise():
    """White input, 1 % output noise: rank(W) exceeds n_u l + n when n is below the true order 2,
    falls short when n is above it, and only n = 2 passes ((4.42) is not tested as '>=')."""
    rng = np.random.default_rng(1)
    u = rng.standard_normal(3000)
    seg = _segment_451(u, [0.0, 0.0], 0.01, rng)
    verdicts = {n: theorem1_test([seg], n=n, ell=n + 2) for n in (1, 2, 3, 4)}
    assert [v.passes for v in verdicts.values()] == [False, True, False, False]
    assert verdicts[1].rank_state == 2 and "more than n = 1" in verdicts[1].reason()
    assert verdicts[3].rank_state == 2 and "not excited" in verdicts[3].reason()
    # with the noise level given, the same verdicts (the floor is then sqrt(j) + sqrt(p) in noise units)
    known = {n: theorem1_test([seg], n=n, ell=n + 2, noise_std=0.01).passes for n in (1, 2, 3)}
    assert known == {1: False, 2: True, 3: False}
    # a noise level far above the truth hides the weak second state direction: honest failure, not '>='
    assert not theorem1_test([seg], n=2, ell=4, noise_std=1.0).passes


def test_theorem1_bad_arguments():
    seg = _segment_451(np.random.default_rng(0).standard_normal(100), [0.0, 0.0])
    with pytest.raises(ValueError, match="l > n"):
        theorem1_test([seg], n=2, ell=2)
    with pytest.raises(TypeError, match="integer"):
        theorem1_test([seg], n=2.5, ell=4)
    with pytest.raises(TypeError, match="integer"):
        theorem1_test([seg], n=2, ell=3.0)
    with pytest.raises(ValueError, match="noise_std"):
        theorem1_test([seg], n=2, noise_std=-1.0)
    with pytest.raises(ValueError, match="fewer than l"):
        theorem1_test([(seg[0][:2], seg[1][:2])], n=2, ell=3)
    bad = seg[1].copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        theorem1_test([(seg[0], bad)], n=2)
