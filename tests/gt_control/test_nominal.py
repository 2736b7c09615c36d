"""The design plant chosen among the identified family by the family cost J(p) (gt_control.nominal).

``data/live_family_demo6.json`` is the family stage 1 of ``make demo`` identified on one 10 Hz stream on
2026-12-22 (order 6, fits 62-78 %). With K_p designed on its 0.6 plant (the paper's choice) the 5 % load-step
speed peaks on the nonlinear simulator fell by 6 % on average and the T5 peak rose at 0.6; J(p) picks the
0.8 plant. The peaks are measured on gt_sim, independently of the models J is computed on.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gt_control.design import design_outer_loop
from gt_bringup.evaluation import run_step
from gt_control.h2 import H2AssumptionError
from gt_control.nominal import best_nominal_design, family_cost
from gt_control.plant_io import load_family
from gt_control.supervisor import SupervisorConfig

DATA = Path(__file__).resolve().parent / "data"
NODE_CFG = SupervisorConfig(dt=0.1, u_max=(5.0, 5.0), rate_max=(20.0, 20.0), recover_s=2.0, schedule_step=0.02)
LOADS = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def _points(name: str):
    return [r.to_operating_point() for r in load_family(DATA / name)]


def _peaks(design) -> np.ndarray:
    """(speed %, T5 K) peaks after a 5 % load step at every load, noise off, as the node runs the loop."""
    kw = dict(n_pre=600, n_post=1200, noise=False, cfg=NODE_CFG, sample_rate_hz=10.0, load_filter_s=10.0)
    out = []
    for load in LOADS:
        r = run_step(load, design, **kw)
        if design is not None:
            assert r.active and r.settled, (load, design.nominal_omega)
        out.append(r.peak)
    return np.array(out)


@pytest.fixture(scope="module")
def demo_family():
    pts = _points("live_family_demo6.json")
    return pts, design_outer_loop(pts, 0.6), best_nominal_design(pts, 0.6)


@pytest.fixture(scope="module")
def base_peaks():
    return _peaks(None)


def test_the_family_cost_picks_the_08_plant_and_lists_every_candidate(demo_family):
    pts, fixed, best = demo_family
    assert fixed.nominal_scores == ()
    assert abs(best.nominal_omega - 0.8) < 0.02
    scores = {round(s.omega_bar, 1): s.cost for s in best.nominal_scores}
    assert sorted(scores) == list(LOADS)
    assert scores[0.8] < scores[0.6] - 0.2          # 0.469 against 0.727
    assert math.isclose(family_cost(fixed), scores[0.6], rel_tol=1e-9)


def test_the_chosen_design_lowers_both_peaks_at_every_load_on_the_nonlinear_plant(demo_family, base_peaks):
    _, fixed, best = demo_family
    p_fixed, p_best = _peaks(fixed), _peaks(best)
    change_fixed = p_fixed / base_peaks - 1.0
    change_best = p_best / base_peaks - 1.0
    # the paper's fixed choice on this family: speed -6 % on average, T5 higher at 0.6 (7.16 -> 7.98 K)
    assert change_fixed[:, 0].mean() > -0.15
    assert change_fixed[2, 1] > 0.05
    # the chosen design plant: every peak lower by at least 15 %, speed by 40 % on average (measured 43 %, T5 44 %)
    assert np.all(change_best < -0.15), change_best
    assert change_best[:, 0].mean() < -0.40 and change_best[1:, 1].mean() < -0.35, change_best


def test_the_requested_plant_stays_unless_another_is_better_by_min_gain():
    pts = _points("live_family_0p1s.json")
    kept = best_nominal_design(pts, 0.6, min_gain=1.0)
    assert abs(kept.nominal_omega - 0.6) < 0.02 and len(kept.nominal_scores) == 6
    # a family whose only other candidates are flagged unstable keeps the requested plant without a search
    only = [p if abs(p.omega_bar - 0.6) < 0.02 else replace(p, stable=False) for p in pts]
    d = best_nominal_design(only, 0.6)
    assert abs(d.nominal_omega - 0.6) < 0.02 and [round(s.omega_bar, 1) for s in d.nominal_scores] == [0.6]
    assert sum(s.enabled for s in d.sigmas) == 1      # the unstable models' loads are off


def test_no_usable_plant_and_bad_min_gain_are_refused():
    pts = [replace(p, stable=False) for p in _points("live_family_0p1s.json")]
    with pytest.raises(H2AssumptionError, match="no stable identified plant"):
        best_nominal_design(pts, 0.6)
    with pytest.raises(ValueError, match="min_gain"):
        best_nominal_design(pts, 0.6, min_gain=float("nan"))
