"""The VIGV authority guard (`gt_control.vigv_guard`): a VIGV row that answers the chapter-3 excitation by sitting
at its limits is turned down until the valve monitor can judge the windows again, while the loop stays ACTIVE.

The family is a live demo's (tests/gt_control/data/live_family_vigv.json) whose design on 0.60 puts sigma_VIGV
1.72 at 0.7: with r_e = 2 % its VIGV command sat at its limits at 16-20 % of every window, and the demo judged
no valve window. Counted here from the window's VIGV column and the published limits."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from gt_control.nominal import best_nominal_design
from gt_control.plant_io import load_family
from gt_control.supervisor import Measurement, Mode, OuterLoop, SupervisorConfig
from gt_control.vigv_guard import VigvGuard, VigvGuardConfig

DATA = Path(__file__).parent / "data" / "live_family_vigv.json"
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gt_ident"))


def test_the_guard_lowers_the_authority_only_for_a_sustained_share():
    g = VigvGuard(VigvGuardConfig(window_s=10.0, max_share=0.05, step=0.6, floor=0.2), dt=0.1)
    assert g.n == 100
    for k in range(100):              # 5 % at a limit: not more than the share
        g.record(k % 20 == 19)
        assert not g.update()
    g.record(True)                    # the window slides: 6 of the last 100
    assert g.update() and g.authority == pytest.approx(0.6) and "at 6 %" in g.note
    for _ in range(99):               # counting starts again after a lowering
        g.record(True)
        assert not g.update()
    g.record(True)
    assert g.update() and g.authority == pytest.approx(0.36)
    for _ in range(100):
        g.record(True)
    assert g.update() and g.authority == pytest.approx(0.216)
    for _ in range(100):
        g.record(True)
    assert g.update() and g.authority == pytest.approx(0.2)   # the floor
    for _ in range(100):
        g.record(True)
    assert not g.update() and g.authority == pytest.approx(0.2)
    g.reset()
    assert g.authority == 1.0 and g.note == ""
    off = VigvGuard(VigvGuardConfig(window_s=0.0), dt=0.1)
    for _ in range(1000):
        off.record(True)
    assert not off.update() and off.authority == 1.0
    for bad in (dict(window_s=-1.0), dict(max_share=0.0), dict(step=1.0), dict(floor=0.0)):
        with pytest.raises(ValueError):
            VigvGuardConfig(**bad)


@pytest.fixture(scope="module")
def design():
    return best_nominal_design([r.to_operating_point() for r in load_family(DATA)], 0.6)


def test_the_supervisor_applies_the_authority_to_the_vigv_row_only(design):
    cfg = SupervisorConfig(dt=0.1, u_max=(5.0, 5.0), rate_max=(20.0, 20.0), recover_s=0.0,
                           vigv_guard=VigvGuardConfig(window_s=5.0))
    ol = OuterLoop(cfg, enabled=True)
    assert ol.set_model(design) == ""
    y0 = design.schedule.at(0.7).y_bar[0]
    rng = np.random.default_rng(0)
    serials = set()
    for k in range(400):              # a speed swinging +-1.5 % around its operating point: VIGV at its limits
        c = ol.tick(0.1 * k, Measurement(0.1 * k, (y0 + 1.5 * rng.uniform(-1, 1),), 0.7))
        assert c.mode == Mode.ACTIVE
        serials.add(ol.point_serial)
    assert ol.vigv_authority < 1.0 and len(serials) >= 2 and "VIGV authority lowered" in ol.vigv_note
    held, applied = ol.point, ol.applied_point
    assert applied.sigma[0] == held.sigma[0]
    assert applied.sigma[1] == pytest.approx(held.sigma[1] * ol.vigv_authority)
    ol.set_enabled(False)
    ol.set_enabled(True)              # enabled again: full authority, a new point
    assert ol.vigv_authority == 1.0 and ol.applied_point == ol.point
    assert ol.set_model(design) == "" and ol.vigv_authority == 1.0


def test_with_the_guard_the_valve_is_judged_and_the_fault_found_with_the_loop_active(design):
    import outer_sim
    from outer_sim import CFG
    from outer_sim import sim_loop as _loop

    from gt_ident.hammerstein.outer_loop import vigv_limited_share
    from gt_ident.online.pipeline import Verdict, baseline_from, refit

    def window(seed, scale=None, cfg=outer_sim.SUPERVISOR):
        w, paths, active = outer_sim.closed_loop_window(design, seed=seed, load=0.7, r_e_amp=2.0, n_pre=6600,
                                                        scale=scale, cfg=cfg)
        assert active == 1.0
        return w, paths, vigv_limited_share(paths[-1], w["outer_vigv"], 0.1)[0]

    import dataclasses
    w, paths, unguarded = window(30, cfg=dataclasses.replace(outer_sim.SUPERVISOR,
                                                             vigv_guard=VigvGuardConfig(window_s=0.0)))
    assert unguarded > 0.12                                  # without the guard: refused (> 10 %)
    assert "VIGV command at its limits" in refit(w, 0.1, _loop(), CFG, None, outer=paths).reason
    w, paths, share = window(30)
    assert [round(p.vigv_gain / paths[0].vigv_gain, 3) for p in paths] == [1.0, 0.6]    # one lowering
    # the fuel path is the same, the condition is not: the VIGV gain is part of the baseline's key
    assert paths[0].transfer_q()[0].tolist() == paths[1].transfer_q()[0].tolist()
    assert paths[0].fingerprint != paths[1].fingerprint
    assert share < 0.05
    first = refit(w, 0.1, _loop(), CFG, None, outer=paths)
    assert first.verdict is Verdict.NO_BASELINE, first.reason
    base = baseline_from(first, 0.02, _loop())
    w, paths, _ = window(31)
    healthy = refit(w, 0.1, _loop(), CFG, base, outer=paths)
    assert healthy.verdict is Verdict.HEALTHY, healthy.reason
    fouled = []
    for seed in (53, 54):          # a window may be INVALID (an unstable plant estimate), never HEALTHY
        w, paths, _ = window(seed, scale=1.0)
        fouled.append(refit(w, 0.1, _loop(), CFG, base, outer=paths))
    assert not any(r.verdict is Verdict.HEALTHY for r in fouled), [r.reason for r in fouled]
    found = [r for r in fouled if r.verdict is Verdict.FAULT]
    assert found and all(52.0 <= r.health.argmax_u <= 63.0 for r in found), [r.reason for r in fouled]
