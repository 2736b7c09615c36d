"""The outer-loop design on generalized plants identified by COBRA (gt_ident) from gt_sim (5.4).

Integration of three packages' cores: gt_sim runs the chapter-5 experiment at six loads, gt_ident
identifies G_ell (order 6, strictly proper) with its (5.5) scalings, gt_control designs K_p at 0.6,
scales it (5.29) and is checked on every identified plant (Figs 5.9-5.11 figures).
"""
from __future__ import annotations

import numpy as np
import pytest

cobra_experiment = pytest.importorskip("gt_ident.cobra.experiment")
cobra_family = pytest.importorskip("gt_ident.cobra.family")

from gt_control.control_report import evaluate_design  # noqa: E402
from gt_control.closed_loop import summarize  # noqa: E402
from gt_control.design import OperatingPoint, design_outer_loop  # noqa: E402
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig  # noqa: E402


@pytest.fixture(scope="module")
def identified():
    sig = cobra_experiment.family_signals(seed=0)
    fam = cobra_family.identify_family(sig, cobra_family.IdentSettings(order=6, feedthrough=False))
    return fam, [OperatingPoint.from_identified(g) for g in fam]


@pytest.fixture(scope="module")
def design(identified):
    return design_outer_loop(identified[1])


def test_adapter_keeps_partition_scalings_and_verdict(identified):
    fam, pts = identified
    for g, p in zip(fam, pts):
        assert (p.plant.n_w, p.plant.n_u, p.plant.n_z, p.plant.n_y) == (1, 2, 2, 3)
        assert p.plant.dt == pytest.approx(0.25)
        assert np.allclose(p.w_y, g.scaling.W_y) and np.allclose(p.w_u, g.scaling.W_u)
        assert np.allclose(p.y_bar, g.scaling.y_bar)
        assert p.stable == g.stable and p.omega_bar == pytest.approx(g.omega_bar)


def test_design_on_identified_plants_improves_every_load(design, identified):
    assert abs(design.nominal_omega - 0.6) < 0.01
    assert all(s.enabled for s in design.sigmas)
    s = summarize(evaluate_design(identified[1], design))
    assert s.stable_all_loads
    assert s.worst_point_change < 0                      # no load worse than the existing loop
    assert s.speed_peak_reduction_mean > 0.2             # paper: 20 % (speed) with scaling ...
    assert s.temp_peak_reduction_mean > 0.15             # ... and 31 % (T5); see bench_h2 for ours


def test_supervisor_runs_the_identified_design_in_physical_units(design, identified):
    """Physical N_GP around the identified operating mean gives a bounded, scaled command."""
    ol = OuterLoop(SupervisorConfig(dt=0.25), enabled=True)
    assert ol.set_model(design) == ""
    y_bar = float(identified[1][3].y_bar[0])             # the 0.6 plant (sorted by decreasing load)
    t = 0.0
    for k in range(40):
        c = ol.tick(t, Measurement(t, (y_bar - (0.2 if k > 10 else 0.0),), 0.6))
        t += 0.25
    assert c.mode == Mode.ACTIVE
    assert c.u[0] > 0                                     # speed dropped -> more fuel
    assert all(abs(u) <= m for u, m in zip(c.u, SupervisorConfig().u_max))


def test_identified_feedthrough_violates_assumption_7_unless_dropped():
    """gt_ident's default COBRA settings estimate D (|D22| ~ 1e-6): refused unless dropped for synthesis."""
    from gt_control.h2 import H2AssumptionError
    sig = cobra_experiment.family_signals(seed=0)
    fam = cobra_family.identify_family(sig, cobra_family.IdentSettings(order=6, feedthrough=True))
    pts = [OperatingPoint.from_identified(g) for g in fam]
    assert max(np.max(np.abs(p.plant.D22)) for p in pts) > 0
    with pytest.raises(H2AssumptionError, match="Assumption 7"):
        design_outer_loop(pts)
    d = design_outer_loop(pts, drop_feedthrough=True)
    assert all(s.enabled for s in d.sigmas)
    assert summarize(evaluate_design(pts, d)).stable_all_loads
