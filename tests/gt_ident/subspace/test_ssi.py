"""Single-segment SSI (4.3)-(4.22) and the block-Hankel helpers."""
from __future__ import annotations


import control
import numpy as np
import pytest

from ssi_fixtures import example_451, random_mimo  # noqa: E402

from gt_ident.subspace.hankel import (block_hankel, hankel_gram, hankel_r, min_samples, segment_layout,  # noqa: E402
                             stacked_order)
from gt_ident.subspace.identifiability import IdentifiabilityError  # noqa: E402
from gt_ident.subspace.ssi import METHODS, OrderWarning, identify  # noqa: E402
from gt_ident.subspace.invariants import compare_systems, markov_parameters, poles, simulate  # noqa: E402


def test_block_hankel_layout_and_grams():
    x = np.arange(40.0).reshape(20, 2)
    h = block_hankel(x, 4)
    assert h.shape == (8, 17)
    np.testing.assert_array_equal(h[2:4, 5], x[6])          # block row 1, column 5 = x[1 + 5]
    rng = np.random.default_rng(0)
    z = rng.standard_normal((300, 3))
    st, ln = segment_layout([90, 41, 169])
    hc = np.hstack([block_hankel(z[s:s + n], 5) for s, n in zip(st, ln)])
    g = hc @ hc.T
    np.testing.assert_allclose(hankel_gram(z, 5, st, ln), g, atol=1e-10 * np.abs(g).max())
    o = stacked_order(5, [1, 2])
    r = hankel_r(z, 5, st, ln, order=o)
    np.testing.assert_allclose(r.T @ r, g[np.ix_(o, o)], atol=1e-10 * np.abs(g).max())
    assert np.allclose(np.tril(r, -1), 0.0)
    assert min_samples(6, 2, 1) == (6 + 2 + 1) * 1 + 6 + 2 + 6 - 1


@pytest.mark.parametrize("method", METHODS)
def test_noise_free_451_all_methods(method):
    true = example_451()
    rng = np.random.default_rng(1)
    u = rng.standard_normal((300, 1))
    x0 = np.array([0.7, -1.2])
    y = simulate(true, u, x0)
    res = identify(u, y, rows=4, method=method)           # order chosen from the singular values
    assert res.order == 2
    assert res.sys.dt == 1.0
    cmp = compare_systems(res.sys, true, n_markov=40)
    assert cmp.markov_max_abs < 1e-8
    assert cmp.pole_max_dist < 1e-8
    np.testing.assert_allclose(simulate(res.sys, u, res.x0[0]), y, atol=1e-8)
    assert np.all(res.fit > 99.9999)   # fit from the statistics: cancellation limits it to ~1e-8
    assert res.singular_values[2] < 1e-8 * res.singular_values[1]


def test_noisy_mimo_recovers_model_and_fit():
    true = random_mimo(3)
    rng = np.random.default_rng(4)
    u = rng.standard_normal((20000, 3))
    y = simulate(true, u, rng.standard_normal(3)) + 0.1 * rng.standard_normal((20000, 2))
    for method in ("moesp", "n4sid", "cva"):
        res = identify(u, y, order=3, rows=8, method=method)
        assert res.factor == "gram"
        cmp = compare_systems(res.sys, true, n_markov=30)
        assert cmp.markov_rel < 0.02, method
        assert cmp.pole_max_dist < 0.02, method
        assert res.fit.shape == (2,) and np.all(res.fit > 90.0)
        # residual RMS ~ the noise level (0.1), from the sufficient statistics alone
        np.testing.assert_allclose(res.rms, 0.1, rtol=0.1)
    auto = identify(u, y, rows=8)
    assert auto.order == 3
    np.testing.assert_allclose(np.sort(np.abs(poles(auto.sys))), np.sort(np.abs(poles(true))), atol=0.02)


def test_order_override_and_markov_shape():
    true = example_451()
    rng = np.random.default_rng(2)
    u = rng.standard_normal((2000, 1))
    y = simulate(true, u)
    # noise-free data of a 2nd-order system do not determine a 3rd state: the model comes with the warning
    # naming the supported order, and the extra state carries no input-output behaviour
    with pytest.warns(OrderWarning, match=r"order 3 is 1 more than the 2 .* zero to rounding.*support order 2"):
        exact = identify(u, y, order=3, rows=4)
    np.testing.assert_allclose(markov_parameters(exact.sys, 30), markov_parameters(true, 30), atol=1e-9)
    yn = y + 0.01 * rng.standard_normal(y.shape)
    with pytest.warns(OrderWarning, match="order 3 is 1 more than the 2"):
        res = identify(u, yn, order=3, rows=4)
    assert res.supported_order == 2 and "order 3" in res.notes[0]
    assert res.sys.nstates == 3 and res.order == 3
    mk = markov_parameters(res.sys, 10)
    assert mk.shape == (10, 1, 1)
    np.testing.assert_allclose(mk, markov_parameters(true, 10), atol=0.01)
    with pytest.raises(ValueError, match="order"):
        identify(u, yn, order=4, rows=4)


def test_bad_input_is_rejected_clearly():
    true = example_451()
    rng = np.random.default_rng(3)
    u = rng.standard_normal((200, 1))
    y = simulate(true, u)
    bad = y.copy()
    bad[57] = np.nan
    with pytest.raises(ValueError, match="NaN/Inf .*sample 57"):
        identify(u, bad, rows=4)
    with pytest.raises(ValueError, match="samples"):
        identify(u[:150], y, rows=4)
    with pytest.raises(ValueError, match=r"rows = 4 is too many for the data: .* 16 rows but only j = 13 columns"):
        identify(u[:20], y[:20], rows=4, order=2)
    with pytest.raises(ValueError, match=r"too little data for order 2: Sontag"):
        identify(u[:21], y[:21], rows=3, order=2)
    const = np.ones((200, 1))
    with pytest.raises(IdentifiabilityError, match=r"rank\(U_8\) = 1 < n_u\*L = 8"):
        identify(const, simulate(true, const), rows=4)
    with pytest.raises(ValueError, match="method"):
        identify(u, y, rows=4, method="foo")
    with pytest.raises(IdentifiabilityError):
        identify(u, np.zeros_like(y), rows=4)


def test_python_control_model_is_usable():
    true = example_451()
    u = np.random.default_rng(5).standard_normal((200, 1))
    res = identify(u, simulate(true, u), rows=4, dt=0.25)
    assert isinstance(res.sys, control.StateSpace) and res.sys.dt == 0.25
    np.testing.assert_allclose(control.dcgain(res.sys), control.dcgain(true), rtol=1e-8)
