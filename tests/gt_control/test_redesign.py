"""One (re)design as the node's design worker runs it: a design and its hold factor, or no design with the
reason; and the note the node shows for it."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from gt_control.plant_io import load_family
from gt_control.redesign import design_note, redesign

FAMILY = Path(__file__).resolve().parent / "data" / "live_family_demo6.json"


@pytest.fixture(scope="module")
def records():
    return load_family(FAMILY)


def test_a_design_on_the_nominal_plant_held_over_two_samples(records):
    out = redesign(records, 0.6, False, 0.05)
    assert out.failure == "" and out.hold == 2
    assert out.design.nominal_omega == pytest.approx(0.6003708)
    assert design_note(out.design, out.hold) == ("designed on 0.60 at 0.1 s (every 2 samples, held); "
                                                 "loads 0.40, 0.50, 0.60, 0.70, 0.80, 0.90")


def test_before_the_signal_period_is_known_there_is_no_hold(records):
    out = redesign(records[:2], 0.6, False, None)
    assert out.failure == "" and out.hold is None
    assert design_note(out.design, None) == "designed on 0.80 at 0.1 s; loads 0.80, 0.90"


def test_by_the_family_cost_the_note_lists_the_candidates(records):
    out = redesign(records[:2], 0.9, True, 0.1)
    assert out.hold == 1
    note = design_note(out.design, out.hold)
    costs = ", ".join(f"{s.omega_bar:.2f}: {s.cost:.3f}" for s in out.design.nominal_scores)
    assert note.startswith(f"designed on {out.design.nominal_omega:.2f} (family cost J {costs}) at 0.1 s "
                           "(every 1 samples, held); loads 0.80, 0.90")
    assert [round(s.omega_bar, 2) for s in out.design.nominal_scores] == [0.8, 0.9]


def test_a_design_period_not_a_multiple_of_the_signal_period_is_not_used(records):
    out = redesign(records[:2], 0.6, False, 0.03)
    assert out.design is None and out.hold is None
    assert out.failure.startswith("model not used: controller sample period 0.1 s is not an integer multiple "
                                  "of the signal period 0.03 s")


def test_a_family_without_a_stable_plant_is_no_design(records):
    unstable = [replace(r, stable=False) for r in records[:2]]
    for from_family in (False, True):
        out = redesign(unstable, 0.6, from_family, 0.1)
        assert out.design is None
        assert out.failure == "design failed: no stable identified plant to design on"
