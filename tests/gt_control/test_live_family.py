"""The outer loop on a plant family the live graph identified (gt_sim, one 10 Hz stream, COBRA at 0.1 s).

``data/live_family_0p1s.json`` is the family stage 1 of ``make demo`` identified on 2026-12-22 (order 6,
fits 64-76 %). Designed with the old robustness rule of (5.29) (every output gain scaled *together* by
3 and 1/3), its load-0.9 scaling sigma = (2.70, 1.36) cycled between the VIGV limits on the nonlinear
simulator and raised the 5 % load-step speed peak from 0.865 % to 1.12 % live (1.29 % offline). The rule is
now per channel; these tests check that on this family, on the model and on the nonlinear plant.
"""
from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gt_control.closed_loop import scaled_controller
from gt_control.design import design_outer_loop
from gt_bringup.evaluation import run_step
from gt_control.h2 import closed_loop_matrices
from gt_control.plant_io import load_family
from gt_control.supervisor import SupervisorConfig

FAMILY = Path(__file__).resolve().parent / "data" / "live_family_0p1s.json"
OLD_SIGMA_09 = np.array([2.697, 1.358])     # what the joint rule chose at load 0.9 on this family
# the node's defaults (gt_control/config/control.yaml, node.py): limits, schedule hysteresis, load filter
NODE_CFG = SupervisorConfig(dt=0.1, u_max=(5.0, 5.0), rate_max=(20.0, 20.0), recover_s=2.0, schedule_step=0.02)


@pytest.fixture(scope="module")
def family():
    points = [r.to_operating_point() for r in load_family(FAMILY)]
    return points, design_outer_loop(points, 0.6)


def radius(P, K, sigma) -> float:
    Ks = scaled_controller(K, np.asarray(sigma, float))
    return float(np.max(np.abs(np.linalg.eigvals(closed_loop_matrices(P, Ks.A, Ks.B, Ks.C, Ks.D)[0]))))


def test_the_old_choice_passes_the_joint_check_but_not_per_channel(family):
    points, d = family
    P = next(p for p in points if abs(p.omega_bar - 0.9) < 0.02).plant.select_measurements([0])
    K = d.controller
    joint = [radius(P, K, OLD_SIGMA_09 * g) for g in (1.0, 3.0, 1.0 / 3.0)]
    assert max(joint) < 1.0 - 1e-3
    assert radius(P, K, [OLD_SIGMA_09[0], 0.0]) > 1.0      # the fuel path alone is unstable on the model
    assert max(radius(P, K, OLD_SIGMA_09 * np.array(c)) for c in itertools.product((3.0, 1 / 3.0), repeat=2)) > 1.0


def test_every_chosen_sigma_survives_each_gain_x3_or_div3(family):
    points, d = family
    K = d.controller
    for p, s in zip(sorted(points, key=lambda p: p.omega_bar), d.sigmas):
        assert s.enabled, (p.omega_bar, s.reason)
        P = p.plant.select_measurements([0])
        for c in itertools.product((1.0, 3.0, 1 / 3.0), repeat=2):
            assert radius(P, K, s.sigma * np.array(c)) < 1.0 - 1e-3, (p.omega_bar, s.sigma, c)
    s09 = d.sigmas[-1].sigma
    assert not np.allclose(s09, OLD_SIGMA_09, atol=0.05)


def _step(load, design):
    return run_step(load, design, n_pre=600, n_post=1200, noise=True, cfg=NODE_CFG, sample_rate_hz=10.0,
                    load_filter_s=10.0)


def test_load_step_at_09_on_the_nonlinear_plant(family):
    """-5 % load step at 0.9 on gt_sim at 10 Hz, the loop as the node runs it: the design lowers the speed
    peak and does not sit at its limits; the old sigma, forced at 0.9, raises the peak (the test can fail)."""
    _, d = family
    base = _step(0.9, None)
    new = _step(0.9, d)
    sched = d.schedule
    old_sigma = np.array(sched.sigma, float).copy()
    old_sigma[-1] = OLD_SIGMA_09
    old = _step(0.9, replace(d, schedule=replace(sched, sigma=old_sigma)))
    at_limit = lambda r: float(np.mean(np.any(np.abs(r.commands[600:]) >= 4.99, axis=1)))  # noqa: E731
    assert new.active and old.active
    assert new.peak[0] < 0.85 * base.peak[0], (new.peak, base.peak)
    assert at_limit(new) < 0.15, at_limit(new)
    assert old.peak[0] > base.peak[0] and at_limit(old) > 0.5, (old.peak, base.peak, at_limit(old))
