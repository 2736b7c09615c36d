"""The scaled outer loop, designed on COBRA models, run through the supervisor on the nonlinear gt_sim.

A 5 % load step (of maximum power) after 20 s at rest; peaks of the speed and T5 errors after the step
are compared with the existing controllers alone (the evaluation beyond the paper).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gt_sim.simulator")
pytest.importorskip("gt_ident.cobra.family")
sys.path.insert(0, str(Path(__file__).resolve().parent))
import nonlinear_runs as nl  # noqa: E402

from gt_control.scaling import ScalingOptions  # noqa: E402


@pytest.fixture(scope="module")
def designs():
    _, d = nl.identified_design(seed=0)
    return d, nl.nominal_only(d)


@pytest.mark.parametrize("load", [0.4, 0.6, 0.9])
def test_scaled_outer_loop_beats_existing_controllers_on_the_nonlinear_plant(designs, load):
    base = nl.run_step(load, None)
    for design in designs:
        r = nl.run_step(load, design)
        assert nl.settled_and_active(r)                   # never fell back, no sustained oscillation
        #   (T5 need not return to its pre-step value: off the T5 limit the VIGV follow a schedule)
        assert np.all(r.peak < 0.9 * base.peak)            # both channels at least 10 % better
        assert np.all(np.abs(r.commands) < nl.CFG.u_max[0])  # never saturated


def test_plain_529_sigma_destabilises_the_nonlinear_plant_at_high_load():
    """Why scaling.py imposes a gain margin: sigma from plain (5.29) on the models oscillates on gt_sim."""
    _, plain = nl.identified_design(seed=0, opts=ScalingOptions(gain_margin=1.0))
    base = nl.run_step(0.8, None)
    r = nl.run_step(0.8, plain)
    assert r.peak[0] > base.peak[0] and r.tail_p2p[0] > 0.1 * r.peak[0]
    assert not nl.settled_and_active(r)
