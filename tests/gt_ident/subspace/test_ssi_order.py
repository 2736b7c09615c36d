"""Honest orders and resource bounds of the subspace identification."""
from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

from ssi_fixtures import random_mimo  # noqa: E402

from gt_ident.subspace import identify, identify_segments  # noqa: E402
from gt_ident.subspace.segments import identify_batches  # noqa: E402
from gt_ident.subspace.bounds import max_supported_order, memory_estimate  # noqa: E402
from gt_ident.subspace.invariants import compare_systems, simulate  # noqa: E402
from gt_ident.subspace.order import choose_order, reflect_unstable, supported_order  # noqa: E402
from gt_ident.subspace.ssi import OrderWarning  # noqa: E402


def _noisy_order3(n: int, seed: int) -> tuple:
    """True order 3 (n_u = 3, n_y = 2), white inputs, 10 % output noise, ``n`` samples: (truth, u, y)."""
    true = random_mimo(1)
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 3))
    return true, u, simulate(true, u) + 0.1 * rng.standard_normal((n, 2))


@pytest.fixture(scope="module")
def noisy3():
    """`_noisy_order3` with N = 20,000."""
    return _noisy_order3(20000, seed=0)


def test_supported_order_counts_singular_values_above_noise():
    sv = np.array([10.0, 5.0, 2.0, 0.015, 0.011, 0.010, 0.010, 0.009])   # noise bulk ~0.01
    assert supported_order(sv, 7) == 3 and choose_order(sv, 7) == 3
    exact = np.array([3.0, 1.0, 1e-15, 1e-16])
    assert supported_order(exact, 3) == 2
    dominant = np.array([100.0, 1.0, 0.5, 0.01, 0.009, 0.008])    # a weak true mode behind a dominant one
    assert choose_order(dominant, 5) == 1 and supported_order(dominant, 5) == 3


@pytest.fixture(scope="module")
def noisy3_long():
    """`_noisy_order3` with N = 100,000, where orders 6, 8 and 18 must not end in "Â is unstable"."""
    return _noisy_order3(100000, seed=7)


def _check_excess_model(res, true, order, ref_err):
    """Stable, of the requested order, the warning in ``notes``, and input-output behaviour as good as the
    order-3 model's (the truth is the reference, not the code's own output)."""
    assert res.order == order and res.sys.nstates == order and res.supported_order == 3
    assert res.notes and res.notes[0].startswith(f"order {order} is {order - 3} more than the 3")
    assert np.abs(np.linalg.eigvals(np.asarray(res.sys.A))).max() < 1.0
    cmp = compare_systems(res.sys, true, n_markov=40)
    assert cmp.markov_rel < 2.0 * ref_err.markov_rel + 1e-3, (cmp, ref_err)
    assert cmp.freq_max_rel < 4.0 * ref_err.freq_max_rel + 2e-3, (cmp, ref_err)


@pytest.mark.parametrize("order", [4, 5, 6, 8, 12, 18])
def test_overspecified_order_returns_stable_model_with_warning(noisy3, order):
    true, u, y = noisy3
    ref = compare_systems(identify(u, y, order=3, rows=10).sys, true, n_markov=40)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = identify(u, y, order=order, rows=10)
    msgs = [str(w.message) for w in caught if isinstance(w.message, OrderWarning)]
    assert msgs and msgs[0] == res.notes[0] and "the data support order 3" in msgs[0]
    assert not any(isinstance(w.message, RuntimeWarning) for w in caught)     # no numpy noise either
    _check_excess_model(res, true, order, ref)


@pytest.mark.parametrize("order", [6, 8, 18])
def test_overspecified_order_long_record(noisy3_long, order):
    """N = 1e5: the excess states' eigenvalues outside the unit circle (|λ| up to ~2 at n = 18) would
    overflow the regressors; reflected, the model is stable and as accurate as the order-3 one."""
    true, u, y = noisy3_long
    ref = compare_systems(identify(u, y, order=3, rows=10).sys, true, n_markov=40)
    with pytest.warns(OrderWarning, match=rf"order {order} is {order - 3} more than the 3 .*support order 3"):
        res = identify(u, y, order=order, rows=10)
    _check_excess_model(res, true, order, ref)


def test_correct_order_no_warning(noisy3):
    true, u, y = noisy3
    with warnings.catch_warnings():
        warnings.simplefilter("error", OrderWarning)
        res = identify(u, y, order=3, rows=10)
    assert res.notes == () and res.supported_order == 3
    assert identify(u, y, rows=10).order == 3


@pytest.mark.parametrize("order", [5, 6, 8, 18])
def test_overspecified_noise_free_gives_exact_non_minimal_model(order):
    """Exact data of order 3: the extra singular values are zero to rounding, the extra states are not
    determined; the model is returned with the warning and has the true Markov parameters."""
    true = random_mimo(1)
    u = np.random.default_rng(1).standard_normal((3000, 3))
    y = simulate(true, u)
    with pytest.warns(OrderWarning, match=rf"order {order} is {order - 3} more than the 3 .*zero to rounding"):
        res = identify(u, y, order=order, rows=10)
    assert res.order == order and np.abs(np.linalg.eigvals(np.asarray(res.sys.A))).max() < 1.0
    assert compare_systems(res.sys, true, n_markov=40).markov_rel < 1e-9


def test_overspecified_order_segments_and_batches(noisy3):
    """The multi-segment driver and the map/reduce driver take the same path: same warning, same model."""
    true, u, y = noisy3
    segs = [(u[:7000], y[:7000]), (u[7000:13000], y[7000:13000]), (u[13000:], y[13000:])]
    with pytest.warns(OrderWarning, match="order 8 is 5 more than the 3"):
        one = identify_segments(segs, order=8, rows=10)
    with pytest.warns(OrderWarning, match="order 8 is 5 more than the 3"):
        split = identify_batches([segs[:1], segs[1:]], order=8, rows=10)
    assert one.notes == split.notes
    ref = compare_systems(identify_segments(segs, order=3, rows=10).sys, true, n_markov=40)
    _check_excess_model(one, true, 8, ref)
    assert compare_systems(split.sys, one.sys, n_markov=40).markov_rel < 1e-8


def test_rows_and_order_vs_data_refused_up_front():
    true = random_mimo(1)
    rng = np.random.default_rng(2)
    u = rng.standard_normal((2934, 3))
    y = simulate(true, u) + 0.1 * rng.standard_normal((2934, 2))
    t0 = time.process_time()                       # CPU seconds of this process, whatever the machine's load
    with pytest.raises(ValueError, match=r"rows = 300 is too many .* 3000 rows but only j = 2335 columns"):
        identify(u, y, rows=300)
    # Sontag: j >= (L + n + 1) n_u + L + n with L = 2 rows; at rows = 200, j = 2535 carries n <= 233
    assert max_supported_order([2934], 200, 3) == (2535 - 400 - 401 * 3) // 4 == 233
    with pytest.raises(ValueError, match=r"too little data for order 300.*at most n = 233"):
        identify(u, y, rows=200, order=300)
    with pytest.raises(ValueError, match="MiB .* more than max_memory"):
        identify(u, y, rows=10, max_memory=1 << 20)
    assert time.process_time() - t0 < 2.0          # refused before any heavy work
    assert memory_estimate(3, 2, 10, 3, 10**6, 1) > 8 * 5 * 10**6


def test_argument_types_dt_and_complex_refused():
    true = random_mimo(1)
    u = np.random.default_rng(3).standard_normal((500, 3))
    y = simulate(true, u)
    for kw, err, pat in ((dict(order=2.0), TypeError, "order must be an integer"),
                         (dict(rows=10.5), TypeError, "rows must be an integer"),
                         (dict(rows=True), TypeError, "rows must be an integer"),
                         (dict(rows=1), ValueError, "rows must be >= 2"),
                         (dict(order=0), ValueError, "order must be >= 1"),
                         (dict(dt=0), ValueError, "dt must be finite and > 0"),
                         (dict(dt=float("nan")), ValueError, "dt must be finite"),
                         (dict(dt="1"), TypeError, "dt must be a positive number")):
        with pytest.raises(err, match=pat):
            identify(u, y, rows=kw.pop("rows", 5), **kw)
    with pytest.raises(TypeError, match="complex"):
        identify(u + 0.5j, y, rows=5)
    with pytest.raises(TypeError, match="complex"):
        identify_segments([(u, y + 1j)], rows=5)
    assert identify(u, y, order=np.int64(3), rows=np.int32(5)).order == 3


def test_denormal_and_huge_data_scaled_exactly():
    true = random_mimo(1)
    rng = np.random.default_rng(4)
    u = rng.standard_normal((3000, 3))
    y = simulate(true, u) + 0.01 * rng.standard_normal((3000, 2))
    ref = identify(u, y, order=3, rows=10)
    t0 = time.process_time()
    tiny = identify(u * 1e-310, y * 1e-310, order=3, rows=10)       # denormal values
    assert time.process_time() - t0 < 10.0
    assert compare_systems(tiny.sys, ref.sys, n_markov=30).markov_rel < 1e-9
    big = identify(u * 1e150, y * 1e150, order=3, rows=10)
    assert compare_systems(big.sys, ref.sys, n_markov=30).markov_rel < 1e-9
    np.testing.assert_allclose(big.rms, ref.rms * 1e150, rtol=1e-9)


def test_reflect_unstable_moves_only_the_outside_eigenvalues():
    """λ -> 1/conj(λ) for |λ| > 1, the rest kept; checked against the eigenvalues set by construction."""
    rng = np.random.default_rng(11)
    lam = np.array([1.25, -0.5, 0.3, 1.1 + 0.4j, 1.1 - 0.4j, 0.6 + 0.7j, 0.6 - 0.7j, -2.5])
    blocks = [np.array([[v.real]]) for v in lam if v.imag == 0]
    blocks += [np.array([[v.real, v.imag], [-v.imag, v.real]]) for v in lam if v.imag > 0]
    t = np.zeros((8, 8))
    k = 0
    for b in blocks:
        t[k:k + b.shape[0], k:k + b.shape[0]] = b
        k += b.shape[0]
    v = rng.standard_normal((8, 8))
    a = v @ t @ np.linalg.inv(v)
    a2, count = reflect_unstable(a)
    assert count == 4
    want = np.where(np.abs(lam) > 1, 1.0 / np.conj(lam), lam)
    got = np.linalg.eigvals(a2)
    # round-off of building A = V T V^-1 and of its eigenproblem: ~ eps cond(V)^2 (cond(V) ~ 2.9e3 here, so
    # ~1.8e-9; a fixed 1e-9 failed on another machine's LAPACK kernels with 2.1e-9)
    tol = 10.0 * np.finfo(float).eps * np.linalg.cond(v) ** 2
    assert np.abs(np.sort_complex(got) - np.sort_complex(want)).max() < tol
    ev, vec = np.linalg.eig(a)          # the stable modes keep their eigenvectors (the invariant subspace)
    for j in np.flatnonzero(np.abs(ev) < 1):
        assert np.linalg.norm(a2 @ vec[:, j] - ev[j] * vec[:, j]) < 1e-9
    stable = a * 0.3 / np.abs(np.linalg.eigvals(a)).max()
    same, none = reflect_unstable(stable)
    assert none == 0 and np.array_equal(same, stable)


def test_order_beyond_the_window_refused_naming_the_supported_order():
    """Only where no model can be formed (n > (rows-1) n_y: no shift invariance) is the order refused."""
    true = random_mimo(1)
    rng = np.random.default_rng(4)
    u = rng.standard_normal((3000, 3))
    y = simulate(true, u) + 0.1 * rng.standard_normal((3000, 2))
    with pytest.raises(ValueError, match=r"order 19 outside 1\.\.18 .*no model can be formed.*support order 3\)"):
        identify(u, y, order=19, rows=10)
