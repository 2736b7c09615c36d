"""Multi-segment SSI (4.25)-(4.36): example 4.5.1, noisy MIMO segments, gaps, map/reduce."""
from __future__ import annotations


import numpy as np
import pytest

from ssi_fixtures import example_451, noisy_segments, random_mimo, two_sine_segments  # noqa: E402

from gt_ident.subspace import Segment  # noqa: E402
from gt_ident.subspace.identifiability import IdentifiabilityError  # noqa: E402
from gt_ident.subspace.ssi import identify  # noqa: E402
from gt_ident.subspace.segments import identify_batches, identify_record, identify_segments, split_record  # noqa: E402
from gt_ident.subspace.invariants import compare_systems, prediction_error, similarity_transform, simulate  # noqa: E402


def test_451_two_segments_fail_alone_pass_together():
    segs, x0_true = two_sine_segments()
    for seg in segs:
        with pytest.raises(IdentifiabilityError, match=r"rank\(U_6\) = 4 < n_u\*L = 6") as info:
            identify_segments([seg], order=2, rows=3)
        assert info.value.test is not None and not info.value.test.passes_u
    res = identify_segments(segs, rows=3, per_segment_tests=True)
    assert res.order == 2
    assert res.rank_test.passes and res.rank_test.rank_u == 6 and res.rank_test.rank_w == 8
    assert [t.rank_u for t in res.segment_tests] == [4, 4]
    assert [t.rank_w for t in res.segment_tests] == [6, 6]
    assert not any(t.passes for t in res.segment_tests)
    true = example_451()
    cmp = compare_systems(res.sys, true, n_markov=60)
    assert cmp.markov_max_abs < 1e-8
    # each segment is reproduced from its own initial state
    assert res.x0.shape == (2, 2)
    for (u, y), x0 in zip(segs, res.x0):
        np.testing.assert_allclose(simulate(res.sys, u, x0), y, atol=1e-8)
    # and those states are the true ones in the true coordinates (Definition 1)
    t = similarity_transform(res.sys, true)
    for x0, xt in zip(res.x0, x0_true):
        np.testing.assert_allclose(t @ x0, xt, atol=1e-8)


def _overall(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e ** 2)))


@pytest.mark.parametrize("count", [2, 3, 4, 5])
def test_noisy_mimo_concatenated_beats_single_and_naive(count):
    true = random_mimo(0)
    rng = np.random.default_rng(100 + count)
    segs = noisy_segments(true, count, rng)
    uv = rng.standard_normal((2000, 3))
    yv = simulate(true, uv, rng.standard_normal(3))
    res = identify_segments(segs, order=3, rows=5)
    assert res.x0.shape == (count, 3)
    e_cat = _overall(prediction_error(res.sys, uv, yv)[0])
    e_single = min(_overall(prediction_error(identify(u, y, order=3, rows=5).sys, uv, yv)[0]) for u, y in segs)
    naive = identify(np.vstack([s[0] for s in segs]), np.vstack([s[1] for s in segs]), order=3, rows=5)
    e_naive = _overall(prediction_error(naive.sys, uv, yv)[0])
    assert e_cat < e_single
    assert e_cat < e_naive
    # the per-segment fits come from the statistics: identification residual ~ noise 0.3
    np.testing.assert_allclose(res.rms, 0.3, rtol=0.2)


def test_map_reduce_batches_equal_one_pass():
    true = random_mimo(1)
    rng = np.random.default_rng(7)
    segs = noisy_segments(true, 12, rng, noise=0.1)
    one = identify_segments(segs, order=3, rows=5)
    split = identify_batches([segs[:5], segs[5:6], segs[6:]], order=3, rows=5)
    assert compare_systems(split.sys, one.sys).markov_max_abs < 1e-10
    np.testing.assert_allclose(split.fit, one.fit, atol=1e-9)
    t = similarity_transform(split.sys, one.sys)
    np.testing.assert_allclose(split.x0 @ t.T, one.x0, atol=1e-8)


def test_record_with_gaps_is_split_never_bridged():
    segs, _ = two_sine_segments()
    (u1, y1), (u2, y2) = segs
    u = np.vstack([u1, u2])
    y = np.vstack([y1, y2])
    idx = np.concatenate([np.arange(150), 5000 + np.arange(150)])   # sample-index jump = gap
    pieces = split_record(u, y, idx)
    assert [(p.start, p.length) for p in pieces] == [(0, 150), (150, 150)]
    res, used = identify_record(u, y, idx, rows=3, order=2)
    assert len(used) == 2 and res.segments == ((0, 150), (150, 150))
    assert compare_systems(res.sys, example_451()).markov_max_abs < 1e-8
    # the same record bridged as if contiguous is a different (wrong) data set: the 2-segment rank test
    # succeeds on the split record, while the bridged record has spurious columns across the jump
    bridged = identify(u, y, rows=3, order=2)
    assert compare_systems(bridged.sys, example_451()).markov_max_abs > 1e-3
    # NaN rows split as well, and time stamps with a jump > 1.5 dt
    y_nan = y.copy()
    y_nan[60] = np.nan
    assert [(p.start, p.length) for p in split_record(u, y_nan, idx)] == [(0, 60), (61, 89), (150, 150)]
    ts = 0.1 * idx
    assert len(split_record(u, y, ts, dt=0.1)) == 2
    with pytest.raises(ValueError, match="increasing"):
        split_record(u, y, idx[::-1])


def test_bad_segments_are_rejected():
    segs, _ = two_sine_segments()
    (u1, y1), (u2, y2) = segs
    bad = y2.copy()
    bad[10] = np.inf
    with pytest.raises(ValueError, match="segment 1 contains NaN/Inf .*sample 10"):
        identify_segments([(u1, y1), (u2, bad)], rows=3)
    with pytest.raises(ValueError, match="segment 1 has 5 samples"):
        identify_segments([(u1, y1), (u2[:5], y2[:5])], rows=3)
    with pytest.raises(ValueError, match="inputs"):
        identify_segments([(u1, y1), (np.hstack([u2, u2]), y2)], rows=3)
    const = np.full((150, 1), 2.0)
    with pytest.raises(IdentifiabilityError, match="4.41"):
        identify_segments([(const, simulate(example_451(), const)), (const, simulate(example_451(), const))],
                          rows=3)
    with pytest.raises(ValueError, match="no segments"):
        identify_segments([], rows=3)
    seg = Segment(3, u1, y1)
    assert seg.length == 150


def test_many_short_segments_linear_statistics():
    true = random_mimo(2)
    rng = np.random.default_rng(9)
    segs = []
    for _ in range(400):
        u = rng.standard_normal((40, 3))
        segs.append((u, simulate(true, u, rng.standard_normal(3)) + 0.05 * rng.standard_normal((40, 2))))
    res = identify_segments(segs, order=3, rows=4)
    assert res.x0.shape == (400, 3)
    assert compare_systems(res.sys, true).markov_rel < 0.03
    u, y = segs[17]
    r = y - simulate(res.sys, u, res.x0[17])
    assert np.sqrt(np.mean(r ** 2)) < 0.08


def test_map_reduce_exact_fallback_noise_free():
    segs, _ = two_sine_segments()
    res = identify_batches([[segs[0]], [segs[1]]], rows=3)      # noise-free: maps return exact R factors
    assert res.factor == "qr" and res.order == 2
    assert compare_systems(res.sys, example_451()).markov_max_abs < 1e-8
    for (u, y), x0 in zip(segs, res.x0):
        np.testing.assert_allclose(simulate(res.sys, u, x0), y, atol=1e-8)
    with pytest.raises(IdentifiabilityError, match="4.41"):
        identify_batches([[segs[0]]], rows=3, order=2)
