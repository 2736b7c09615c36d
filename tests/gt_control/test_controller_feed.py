"""The controller the valve monitor is told about: a (design, point) goes out once, with its fuel path, and
again only when the design or the schedule point changes."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from gt_control.controller_feed import ControllerFeed
from gt_control.plant_io import load_family
from gt_control.redesign import redesign
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig

FAMILY = Path(__file__).resolve().parent / "data" / "live_family_demo6.json"
CFG = SupervisorConfig(u_max=(5.0, 5.0), rate_max=(20.0, 20.0), recover_s=0.0, schedule_step=0.02)


@pytest.fixture(scope="module")
def design():
    return redesign(load_family(FAMILY), 0.6, False, 0.1).design


def active_loop(design, load: float = 0.6) -> tuple[OuterLoop, float]:
    loop = OuterLoop(CFG, enabled=True)
    assert loop.set_model(design) == ""
    y = float(design.schedule.at(load).y_bar[0])
    assert loop.tick(1.0, Measurement(1.0, (y,), load)).mode == Mode.ACTIVE
    return loop, y


def test_nothing_before_a_design_and_a_point(design):
    feed = ControllerFeed(CFG)
    loop = OuterLoop(CFG, enabled=True)
    assert feed.change(loop, 1, 0.6) is None
    loop.set_model(design)
    assert feed.change(loop, 1, 0.6) is None               # no schedule point taken yet
    assert feed.key is None


def test_a_new_point_goes_out_once_with_its_fuel_path(design):
    loop, y = active_loop(design)
    feed = ControllerFeed(CFG)
    change = feed.change(loop, 2, 0.601)
    assert change.key == (1, 1) and feed.key == (1, 1) and change.vigv_note == ""
    p = change.path
    assert (p.hold_factor, p.dt, p.load_fraction) == (2, 0.1, 0.601)
    assert (p.u_min, p.u_max, p.rate_max) == (-5.0, 5.0, 20.0)
    assert (p.vigv_min, p.vigv_max, p.vigv_rate_max) == (-5.0, 5.0, 20.0)
    assert p.y_bar == pytest.approx(y) and p.gain == pytest.approx(loop.point.sigma[0] / loop.point.w_u[0])
    assert feed.change(loop, 2, 0.601) is None             # the same (design, point): not sent again
    loop.tick(1.1, Measurement(1.1, (y,), 0.7))            # a whole schedule step away: a new point
    assert feed.change(loop, 2, 0.7).key == (1, 2)


def test_without_a_filtered_load_the_path_says_nan(design):
    loop, _ = active_loop(design)
    assert math.isnan(ControllerFeed(CFG).change(loop, 1, None).path.load_fraction)
