"""Step-load runs of the outer loop on the nonlinear gt_sim, shared by test_nonlinear and bench_h2.

A load step of 5 % of maximum power (+5 %, -5 % at 0.9) after 20 s at rest, 2 min after the step,
4 Hz; the outer loop runs through ``OuterLoop.tick`` exactly as in the node.  The code lives in the core
module gt_bringup.evaluation (the evaluation beyond the paper); this module re-exports it.
"""
from __future__ import annotations

from gt_bringup.evaluation import (LOADS, SUPERVISOR, StepRun, identified_design,  # noqa: F401
                                   identify_points, nominal_only, run_step, settled_and_active)

CFG = SUPERVISOR
