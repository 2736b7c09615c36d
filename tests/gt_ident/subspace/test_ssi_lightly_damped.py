"""Subspace identification at a requested order on lightly damped, noisy, coloured records (a flexible arm's
kind, `ssi_fixtures.flexible_arm`): an Â estimated outside the unit circle is reflected into it and said so,
not refused with a message about the segment's length."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from ssi_fixtures import LIGHTLY_DAMPED, flexible_arm, noise_free_fit

from gt_ident.subspace import IdentifiabilityError, identify
from gt_ident.subspace.order import UnstableEstimateWarning
from gt_ident.subspace.regression import regression_basis
from gt_ident.subspace.ssi import free_response_cause

#: (seed, N, order, method) where Â came out with |λ| 1.02-1.06 (the free-response Gram then reached 1e300)
UNSTABLE = ((1, 1024, 6, "n4sid"), (2, 1024, 6, "moesp"), (2, 1024, 6, "n4sid"), (3, 4096, 4, "moesp"))


@pytest.mark.parametrize("seed,n,order,method", UNSTABLE)
def test_an_unstable_estimate_at_a_requested_order_is_reflected_and_noted(seed, n, order, method):
    u, y, true = flexible_arm(seed, n=n)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = identify(u, y, order=order, rows=10, method=method)
    ours = [w for w in caught if issubclass(w.category, UnstableEstimateWarning)]
    assert len(ours) == 1 and "reflected into it" in str(ours[0].message)
    assert any("outside the unit circle" in note for note in r.notes)
    assert r.order == order and np.max(np.abs(np.linalg.eigvals(r.sys.A))) < 1.0
    assert np.all(np.isfinite(r.x0)) and np.all(np.isfinite(r.fit))


def test_n4sid_is_as_good_as_moesp_over_the_lightly_damped_set():
    """Every case of the set (16 configurations x 2 seeds) identified by both methods, none refused; N4SID's
    noise-free validation fits are as good as MOESP's: the mean difference within a point (measured +0.3 over
    these 32 cases, +0.3 over 64; N4SID better in half of them), the case-to-case spread being tens of points
    for modes this lightly damped at these noise levels."""
    fits = {"moesp": [], "n4sid": []}
    for zeta, noise, n, order in LIGHTLY_DAMPED:
        for seed in (0, 1):
            u, y, true = flexible_arm(seed, n=n, zeta=zeta, noise=noise)
            for m in fits:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fits[m].append(noise_free_fit(identify(u, y, order=order, rows=10, method=m).sys, true))
    gap = np.array(fits["n4sid"]) - np.array(fits["moesp"])
    assert np.all(np.isfinite(gap)) and gap.size == 32
    assert gap.mean() > -1.0, (gap.mean(), fits)
    assert np.median(fits["n4sid"]) > 10.0 and np.median(fits["moesp"]) > 10.0, fits


def test_the_x0_failure_names_a_growing_free_response():
    """The cause the refusal names: an Â on or outside the unit circle (its free response dominates the
    Gram), else the length of the segments."""
    a = np.diag([1.03, 0.5])
    assert "10^13" in free_response_cause(a, np.array([1000])) and "|λ| = 1.03" in free_response_cause(a, [1000])
    assert "too short for order 2" in free_response_cause(np.diag([0.9, 0.5]), np.array([40]))
    assert regression_basis(a, np.ones((1, 2))) is not None


def test_a_short_segment_is_still_refused_with_a_clear_reason():
    u, y, _ = flexible_arm(0, n=1024)
    with pytest.raises((IdentifiabilityError, ValueError)):
        identify(u[:40], y[:40], order=6, rows=10, method="n4sid")
