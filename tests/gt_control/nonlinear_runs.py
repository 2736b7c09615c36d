"""Step-load runs of the outer loop on the nonlinear gt_sim, shared by test_nonlinear and bench_h2.

A load step of 5 % of maximum power (+5 %, -5 % at 0.9) after 20 s at rest, 2 min after the step,
4 Hz; the outer loop runs through ``OuterLoop.tick`` exactly as in the node.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gt_control.design import OperatingPoint, OuterLoopDesign, design_outer_loop
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig

CFG = SupervisorConfig(dt=0.25, u_max=(20.0, 20.0), rate_max=(50.0, 50.0))
LOADS = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


@dataclass(frozen=True)
class StepRun:
    peak: np.ndarray        # (2,) max |speed error|, |T5 error| deviation after the step
    tail_p2p: np.ndarray    # (2,) peak-to-peak over the last 10 s (oscillation / not settled)
    modes: tuple            # supervisor modes after the step (empty without outer loop)
    commands: np.ndarray    # (N, 2) outer-loop commands


def identified_design(seed: int = 0, **kwargs) -> tuple[list[OperatingPoint], OuterLoopDesign]:
    from gt_ident.cobra_experiment import family_signals
    from gt_ident.cobra_family import IdentSettings, identify_family
    fam = identify_family(family_signals(seed=seed), IdentSettings(order=6, feedthrough=False))
    pts = [OperatingPoint.from_identified(g) for g in fam]
    return pts, design_outer_loop(pts, **kwargs)


def nominal_only(design: OuterLoopDesign) -> OuterLoopDesign:
    """The same design with sigma = 1 everywhere (+ K_p without output scaling)."""
    return replace(design, schedule=replace(design.schedule, sigma=np.ones_like(design.schedule.sigma)))


def run_step(load: float, design: OuterLoopDesign | None, n_pre: int = 80, n_post: int = 480,
             noise: bool = False, cfg: SupervisorConfig = CFG, seed: int = 0) -> StepRun:
    from gt_sim import simulator
    sc = simulator.SimConfig(sample_rate_hz=4.0, load_fraction=load, seed=seed,
                             **({} if noise else {"noise": simulator.NOISE_OFF}))
    sim = simulator.Simulator(sc)
    sim.reset()
    ol = None
    if design is not None:
        ol = OuterLoop(cfg, enabled=True)
        reason = ol.set_model(design)
        if reason:
            raise ValueError(f"design refused: {reason}")
    u, e, modes, cmds = (0.0, 0.0), [], [], []
    for k in range(n_pre + n_post):
        if k == n_pre:
            sim.step_load(0.05 if load <= 0.85 else -0.05)
        s = sim.step(*u)
        if ol is not None:
            c = ol.tick(s.t, Measurement(s.t, (s.n_gp,), s.load_fraction))
            u = c.u
            if k >= n_pre:
                modes.append(c.mode)
            cmds.append(c.u)
        e.append((s.speed_ref - s.n_gp, s.t5_ref - s.t5))
    e = np.array(e)
    base = e[n_pre - 5:n_pre].mean(axis=0)
    dev = np.abs(e[n_pre:] - base)
    tail = e[-40:]
    return StepRun(dev.max(axis=0), tail.max(axis=0) - tail.min(axis=0), tuple(modes),
                   np.array(cmds).reshape(-1, 2))


def settled_and_active(r: StepRun) -> bool:
    return all(m == Mode.ACTIVE for m in r.modes) and bool(np.all(r.tail_p2p < 0.02 * r.peak))
