"""Honest orders and resource bounds of the subspace identification (issue #17)."""
from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from ssi_fixtures import random_mimo  # noqa: E402

from gt_ident.subspace import IdentifiabilityError, identify, identify_segments  # noqa: E402
from gt_ident.subspace.bounds import max_supported_order, memory_estimate  # noqa: E402
from gt_ident.subspace.invariants import compare_systems, simulate  # noqa: E402
from gt_ident.subspace.order import choose_order, supported_order  # noqa: E402
from gt_ident.subspace.ssi import OrderWarning  # noqa: E402


@pytest.fixture(scope="module")
def noisy3():
    """True order 3 (n_u = 3, n_y = 2), white inputs, 10 % output noise, N = 20,000."""
    true = random_mimo(1)
    rng = np.random.default_rng(0)
    u = rng.standard_normal((20000, 3))
    return true, u, simulate(true, u) + 0.1 * rng.standard_normal((20000, 2))


def test_supported_order_counts_singular_values_above_noise():
    sv = np.array([10.0, 5.0, 2.0, 0.015, 0.011, 0.010, 0.010, 0.009])   # noise bulk ~0.01
    assert supported_order(sv, 7) == 3 and choose_order(sv, 7) == 3
    exact = np.array([3.0, 1.0, 1e-15, 1e-16])
    assert supported_order(exact, 3) == 2
    dominant = np.array([100.0, 1.0, 0.5, 0.01, 0.009, 0.008])    # a weak true mode behind a dominant one
    assert choose_order(dominant, 5) == 1 and supported_order(dominant, 5) == 3


@pytest.mark.parametrize("order", [4, 5, 6])
def test_overspecified_order_returns_model_with_warning(noisy3, order):
    true, u, y = noisy3
    with pytest.warns(OrderWarning, match=rf"order {order} is {order - 3} more than the 3 the singular values support"):
        res = identify(u, y, order=order, rows=10)
    assert res.order == order and res.sys.nstates == order and res.supported_order == 3
    assert res.notes and f"order {order}" in res.notes[0]
    # the extra states fit noise: the input-output behaviour is still the true one
    assert compare_systems(res.sys, true, n_markov=40).markov_rel < 0.01


def test_correct_order_no_warning(noisy3):
    true, u, y = noisy3
    with warnings.catch_warnings():
        warnings.simplefilter("error", OrderWarning)
        res = identify(u, y, order=3, rows=10)
    assert res.notes == () and res.supported_order == 3
    assert identify(u, y, rows=10).order == 3


def test_overspecified_noise_free_is_refused_naming_the_order():
    true = random_mimo(1)
    u = np.random.default_rng(1).standard_normal((3000, 3))
    y = simulate(true, u)
    for order in (5, 6, 8):
        with pytest.raises(IdentifiabilityError, match=r"the data support order 3: use order <= 3"):
            identify(u, y, order=order, rows=10)


def test_far_overspecified_error_names_the_supported_order(noisy3):
    """When the extra (noise) states cannot be fitted (e.g. unstable spurious modes), the error says that
    the order is the problem and which order the singular values support, not 'input not exciting'."""
    true, u, y = noisy3
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            res = identify(u, y, order=18, rows=10)
        except IdentifiabilityError as exc:
            assert "order 18 is 15 more than the 3" in str(exc) and "support order 3" in str(exc)
        else:
            assert res.supported_order == 3 and any(isinstance(w.message, OrderWarning) for w in caught)
    assert not any(isinstance(w.message, RuntimeWarning) for w in caught)     # no numpy noise either


def test_rows_and_order_vs_data_refused_up_front():
    true = random_mimo(1)
    rng = np.random.default_rng(2)
    u = rng.standard_normal((2934, 3))
    y = simulate(true, u) + 0.1 * rng.standard_normal((2934, 2))
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"rows = 300 is too many .* 3000 rows but only j = 2335 columns"):
        identify(u, y, rows=300)
    # Sontag: j >= (L + n + 1) n_u + L + n with L = 2 rows; at rows = 200, j = 2535 carries n <= 233
    assert max_supported_order([2934], 200, 3) == (2535 - 400 - 401 * 3) // 4 == 233
    with pytest.raises(ValueError, match=r"too little data for order 300.*at most n = 233"):
        identify(u, y, rows=200, order=300)
    with pytest.raises(ValueError, match="MiB .* more than max_memory"):
        identify(u, y, rows=10, max_memory=1 << 20)
    assert time.perf_counter() - t0 < 2.0          # refused before any heavy work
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
    t0 = time.perf_counter()
    tiny = identify(u * 1e-310, y * 1e-310, order=3, rows=10)       # denormal values
    assert time.perf_counter() - t0 < 10.0
    assert compare_systems(tiny.sys, ref.sys, n_markov=30).markov_rel < 1e-9
    big = identify(u * 1e150, y * 1e150, order=3, rows=10)
    assert compare_systems(big.sys, ref.sys, n_markov=30).markov_rel < 1e-9
    np.testing.assert_allclose(big.rms, ref.rms * 1e150, rtol=1e-9)
