"""The scaled outer loop, designed on COBRA models, run through the supervisor on the nonlinear gt_sim.

A 5 % load step (of maximum power) after 20 s at rest; peaks of the speed and T5 errors after the step
are compared with the existing controllers alone (the evaluation beyond the paper, issue 7).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

simulator = pytest.importorskip("gt_sim.simulator")
cobra_experiment = pytest.importorskip("gt_ident.cobra_experiment")
cobra_family = pytest.importorskip("gt_ident.cobra_family")

from gt_control.design import OperatingPoint, design_outer_loop  # noqa: E402
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig  # noqa: E402

CFG = SupervisorConfig(dt=0.25, u_max=(20.0, 20.0), rate_max=(50.0, 50.0))


@pytest.fixture(scope="module")
def designs():
    fam = cobra_family.identify_family(cobra_experiment.family_signals(seed=0),
                                       cobra_family.IdentSettings(order=6, feedthrough=False))
    d = design_outer_loop([OperatingPoint.from_identified(g) for g in fam])
    nominal = replace(d, schedule=replace(d.schedule, sigma=np.ones_like(d.schedule.sigma)))
    return d, nominal


def run_step(load: float, design, n_pre: int = 80, n_post: int = 480):
    """Peak |speed error|, |T5 error| after the step, peak-to-peak over the last 10 s, modes, commands."""
    sim = simulator.Simulator(simulator.SimConfig(sample_rate_hz=4.0, load_fraction=load,
                                                  noise=simulator.NOISE_OFF))
    sim.reset()
    ol = None
    if design is not None:
        ol = OuterLoop(CFG, enabled=True)
        assert ol.set_model(design) == ""
    u, e1, e2, modes, cmds = (0.0, 0.0), [], [], [], []
    for k in range(n_pre + n_post):
        if k == n_pre:
            sim.step_load(0.05 if load <= 0.85 else -0.05)
        s = sim.step(*u)
        if ol is not None:
            c = ol.tick(s.t, Measurement(s.t, (s.n_gp,), s.load_fraction))
            u = c.u
            modes.append(c.mode)
            cmds.append(c.u)
        e1.append(s.speed_ref - s.n_gp)
        e2.append(s.t5_ref - s.t5)
    e = np.column_stack([e1, e2])
    base = e[n_pre - 5:n_pre].mean(axis=0)
    dev = np.abs(e[n_pre:] - base)
    tail = e[-40:]
    return dev.max(axis=0), tail.max(axis=0) - tail.min(axis=0), modes[n_pre:], np.array(cmds)


@pytest.mark.parametrize("load", [0.4, 0.6, 0.9])
def test_scaled_outer_loop_beats_existing_controllers_on_the_nonlinear_plant(designs, load):
    d, nominal = designs
    base, _, _, _ = run_step(load, None)
    for design in (d, nominal):
        peak, tail, modes, cmds = run_step(load, design)
        assert all(m == Mode.ACTIVE for m in modes)           # never fell back
        assert np.all(peak < 0.9 * base)                      # both channels at least 10 % better
        assert np.all(tail < 0.02 * peak)                     # settled after 2 min: no oscillation
        #   (T5 need not return to its pre-step value: off the T5 limit the VIGV follow a schedule)
        assert np.all(np.abs(cmds) < 20.0)                     # never saturated


def test_plain_529_sigma_destabilises_the_nonlinear_plant_at_high_load():
    """Why scaling.py imposes a gain margin: sigma from plain (5.29) on the models oscillates on gt_sim."""
    from gt_control.scaling import ScalingOptions
    fam = cobra_family.identify_family(cobra_experiment.family_signals(seed=0),
                                       cobra_family.IdentSettings(order=6, feedthrough=False))
    plain = design_outer_loop([OperatingPoint.from_identified(g) for g in fam],
                              opts=ScalingOptions(gain_margin=1.0))
    base, _, _, _ = run_step(0.8, None)
    peak, tail, _, _ = run_step(0.8, plain)
    assert peak[0] > base[0] and tail[0] > 0.1 * peak[0]
