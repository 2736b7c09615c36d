"""Family of generalized plants on synthetic closed loops whose gain varies with load (exact truth).

The synthetic loop at load L has output gain g(L) = 1 + 2 (0.9 - L) (controller gain 1/g, so the
closed-loop dynamics are the same at every load and only the input-output gains change — the
assumption of 5.4.1).  Without scaling the family differs by a factor g(0.4)/g(0.9) = 2; the
operating-point scaling must remove it, also at loads that were not used to build the schedule.
"""
from __future__ import annotations

import numpy as np
import pytest

from gt_ident.cobra import CobraError
from gt_ident.cobra.family import (IdentSettings, eigenvalue_table, identify_family,
                                   identify_generalized_plant, peak_spread, sensitivity_spread,
                                   step_w_to_z)
from gt_ident.cobra.synthetic import default_loop, simulate_loop
from gt_ident.cobra.generalized_plant import PhysicalSignals, ScalingSchedule

LOADS = (0.9, 0.8, 0.7, 0.6, 0.5, 0.4)
Y_OP = np.array([100.0, 900.0, 1000.0])


def _gain(load: float) -> float:
    return 1.0 + 2.0 * (0.9 - load)


def _signals(load: float, seed: int) -> PhysicalSignals:
    eta, nu = simulate_loop(default_loop(_gain(load)), 3000, seed=seed, meas_noise=0.003, proc_noise=0.003)
    nu = nu + np.concatenate([[0.0, 0.0], Y_OP])
    return PhysicalSignals(eta=eta, nu=nu, u_operating=np.array([50.0, 30.0]),
                           z_reference=np.array([100.0, 900.0]), omega_max=5.5, omega_bar=load, dt=0.25)


@pytest.fixture(scope="module")
def signals():
    return {L: _signals(L, 100 + k) for k, L in enumerate(LOADS)}


@pytest.fixture(scope="module")
def families(signals):
    scaled = identify_family(signals, IdentSettings(order=6, scaling="unit", normalise_gains=True))
    raw = identify_family(signals, IdentSettings(order=6, scaling="unit", normalise_gains=False))
    return scaled, raw


def test_family_sorted_stable_and_dynamics_identical(families):
    scaled, _ = families
    assert [round(g.omega_bar, 1) for g in scaled] == list(LOADS)
    assert all(g.stable for g in scaled)
    table = eigenvalue_table(scaled)
    assert table.shape == (6, 6)
    truth = np.sort(np.abs(np.linalg.eigvals(np.asarray(default_loop().generalized_plant().A))))
    np.testing.assert_allclose(table[:, 2:], np.tile(truth[2:], (6, 1)), atol=0.012)
    assert all(min(g.fit_z) > 85.0 for g in scaled)


def test_scaling_makes_the_family_alike_and_its_removal_does_not(families):
    scaled, raw = families
    raw_peaks = peak_spread(raw, physical=True)
    scaled_peaks = peak_spread(scaled)
    np.testing.assert_allclose(raw_peaks, 2.0, rtol=0.08)        # the true gain ratio
    assert np.all(scaled_peaks < 1.05), scaled_peaks
    gains = np.array([_gain(L) for L in LOADS])
    expected = gains.std() / gains.mean()                      # 0.24: coefficient of variation
    np.testing.assert_allclose(sensitivity_spread(raw, physical=True), expected, rtol=0.1)
    assert np.all(sensitivity_spread(scaled) < 0.03)


def test_schedule_interpolates_to_held_out_loads(signals, families):
    scaled, _ = families
    fit_loads = (0.9, 0.7, 0.5, 0.4)
    sched = ScalingSchedule.from_plants([g for g in scaled if round(g.omega_bar, 1) in fit_loads])
    raw_held = [identify_generalized_plant(signals[L], IdentSettings(scaling="unit", normalise_gains=False))
                for L in (0.8, 0.6)]
    held = [g.rescaled(sched.at(g.omega_bar)) for g in raw_held]
    ref = np.mean([np.abs(step_w_to_z(g)).max(axis=0) for g in scaled], axis=0)
    for g in held:
        np.testing.assert_allclose(np.abs(step_w_to_z(g)).max(axis=0), ref, rtol=0.05)
    # without the schedule, the same held-out plants in physical units are off by their gain
    phys = [np.abs(step_w_to_z(g, physical=True)).max(axis=0) for g in raw_held]
    assert phys[1][1] / phys[0][1] == pytest.approx(_gain(0.6) / _gain(0.8), rel=0.05)


def test_validation_split_must_leave_samples(signals):
    with pytest.raises(CobraError, match="no validation"):
        identify_generalized_plant(signals[0.6], IdentSettings(n_ident=3000))
