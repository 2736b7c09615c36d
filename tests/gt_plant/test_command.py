"""gt_plant.command.CommandGate: when gt writes, the clamps, bumpless re-activation, the heartbeat, the counts.

The profile limits of the examples: 5 % fuel, 5 deg VIGV, 2 %/s and 20 deg/s; at 10 Hz a sample may move the
fuel offset by 0.2 % and the VIGV offset by 2 deg. Expected ramps are written out sample by sample.
"""
from __future__ import annotations

import math
import random

import pytest

from gt_plant.command import HEARTBEAT_MODULO, CommandGate
from gt_plant.errors import PlantError
from gt_unit.opcua import CommandLimits

T = 0.1
LIMITS = CommandLimits(fuel_offset_pct=5.0, vigv_offset_deg=5.0, fuel_rate_pct_per_s=2.0, vigv_rate_deg_per_s=20.0)


def _run(gate: CommandGate, n: int, fuel, vigv, active=True, permissive=True):
    return [gate.step(fuel, vigv, active, permissive) for _ in range(n)]


def test_a_request_is_reached_at_the_rate_limits_and_then_held():
    gate = CommandGate(LIMITS, T)
    out = _run(gate, 6, 1.0, 3.0)
    assert [o.fuel_offset for o in out] == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0, 1.0], abs=1e-12)
    assert [o.vigv_offset for o in out] == pytest.approx([2.0, 3.0, 3.0, 3.0, 3.0, 3.0], abs=1e-12)
    assert out[-1].fuel_offset == 1.0 and out[-1].vigv_offset == 3.0      # ends on the target exactly
    assert [o.clamped_fuel for o in out] == [True, True, True, True, False, False]
    assert [o.clamped_vigv for o in out] == [True, False, False, False, False, False]
    assert all(o.active and o.reason == "writing" for o in out)
    c = gate.counts
    assert (c.steps, c.active_steps, c.rate_fuel, c.rate_vigv, c.limit_fuel, c.limit_vigv) == (6, 6, 4, 1, 0, 0)


def test_a_request_beyond_the_authority_is_clamped_to_it():
    gate = CommandGate(LIMITS, T)
    out = _run(gate, 30, 7.5, -9.0)
    assert [o.fuel_offset for o in out[:3]] == pytest.approx([0.2, 0.4, 0.6])
    assert out[24].fuel_offset == pytest.approx(5.0) and out[29].fuel_offset == 5.0     # 25 steps of 0.2
    assert [o.vigv_offset for o in out[:4]] == pytest.approx([-2.0, -4.0, -5.0, -5.0])
    assert all(o.clamped_fuel and o.clamped_vigv for o in out)
    assert (gate.counts.limit_fuel, gate.counts.limit_vigv) == (30, 30)
    assert (gate.counts.rate_fuel, gate.counts.rate_vigv) == (24, 2)


def test_negative_offsets_ramp_down_symmetrically():
    gate = CommandGate(LIMITS, T)
    out = _run(gate, 4, -0.5, -3.0)
    assert [o.fuel_offset for o in out] == pytest.approx([-0.2, -0.4, -0.5, -0.5])
    assert [o.vigv_offset for o in out] == pytest.approx([-2.0, -3.0, -3.0, -3.0])


def test_a_changing_request_is_followed_at_the_rate_limit_both_ways():
    gate = CommandGate(LIMITS, T)
    fuel = [o.fuel_offset for o in _run(gate, 3, 0.5, 0.0)] + [o.fuel_offset for o in _run(gate, 5, -0.3, 0.0)]
    assert fuel == pytest.approx([0.2, 0.4, 0.5, 0.3, 0.1, -0.1, -0.3, -0.3])


def test_losing_the_permissive_mid_ramp_zeroes_and_reactivation_ramps_from_zero():
    gate = CommandGate(LIMITS, T)
    up = _run(gate, 3, 2.0, 0.0)
    lost = gate.step(2.0, 0.0, True, False)
    back = _run(gate, 2, 2.0, 0.0)
    assert [o.fuel_offset for o in up] == pytest.approx([0.2, 0.4, 0.6])
    assert (lost.fuel_offset, lost.vigv_offset, lost.active, lost.reason) == (0.0, 0.0, False, "plant permissive off")
    assert [o.fuel_offset for o in back] == pytest.approx([0.2, 0.4])      # from zero, not from 0.6
    assert gate.counts.drops == 1


@pytest.mark.parametrize("mode_active, permissive, reason", [
    (False, True, "controller not active"), (True, False, "plant permissive off"),
    (False, False, "controller not active; plant permissive off"),
    (1, True, "controller not active"), ("yes", True, "controller not active"), (True, None, "plant permissive off"),
])
def test_only_true_activates_and_every_reason_is_given(mode_active, permissive, reason):
    gate = CommandGate(LIMITS, T)
    out = gate.step(1.0, 1.0, mode_active, permissive)
    assert (out.fuel_offset, out.vigv_offset, out.active, out.reason) == (0.0, 0.0, False, reason)


@pytest.mark.parametrize("fuel, vigv", [(math.nan, 1.0), (1.0, math.inf), (-math.inf, math.nan), ("1.0", 1.0),
                                        (True, 1.0)])
def test_a_non_finite_request_on_either_axis_refuses_both(fuel, vigv):
    gate = CommandGate(LIMITS, T)
    _run(gate, 3, 1.0, 1.0)
    out = gate.step(fuel, vigv, True, True)
    assert (out.fuel_offset, out.vigv_offset, out.active) == (0.0, 0.0, False)
    assert out.reason.startswith("refused a non-finite request (fuel ")
    assert gate.counts.refused == 1 and gate.counts.drops == 1


def test_no_request_yet_writes_nothing_and_is_not_a_refusal():
    gate = CommandGate(LIMITS, T)
    out = gate.step(None, None, True, True)
    assert (out.active, out.fuel_offset, out.reason) == (False, 0.0, "no request from the outer loop")
    assert gate.step(1.0, None, True, True).reason == "no request from the outer loop"
    assert gate.counts.refused == 0


def test_a_stale_request_is_not_written():
    gate = CommandGate(LIMITS, T)                       # default: 5 samples = 0.5 s
    assert gate.step(1.0, 0.0, True, True, request_age_s=0.5).active
    stale = gate.step(1.0, 0.0, True, True, request_age_s=0.51)
    assert (stale.active, stale.fuel_offset, stale.reason) == (False, 0.0, "stale request (age 0.51 s > 0.5 s)")
    assert not gate.step(1.0, 0.0, True, True, request_age_s=math.nan).active
    assert gate.counts.stale == 2
    strict = CommandGate(LIMITS, T, max_request_age_s=0.15)
    assert [strict.step(1.0, 0.0, True, True, request_age_s=a).active for a in (0.1, 0.15, 0.2)] == [True, True, False]


def test_the_heartbeat_counts_every_step_active_or_not_and_wraps_at_2_to_the_32():
    gate = CommandGate(LIMITS, T)
    beats = [gate.step(1.0, 0.0, True, True).heartbeat, gate.step(1.0, 0.0, False, True).heartbeat,
             gate.step(math.nan, 0.0, True, True).heartbeat, gate.step(None, None, True, False).heartbeat]
    assert beats == [1, 2, 3, 4] and gate.heartbeat == 4
    wrap = CommandGate(LIMITS, T, heartbeat_start=HEARTBEAT_MODULO - 2)
    assert [wrap.step(0.0, 0.0, True, True).heartbeat for _ in range(3)] == [4294967295, 0, 1]


def test_a_zero_authority_writes_zero_and_a_zero_rate_never_moves():
    no_fuel = CommandGate(CommandLimits(0.0, 5.0, 2.0, 20.0), T)
    out = _run(no_fuel, 3, 1.0, 1.0)
    assert [(o.fuel_offset, o.clamped_fuel) for o in out] == [(0.0, True)] * 3
    assert [o.vigv_offset for o in out] == pytest.approx([1.0, 1.0, 1.0])
    assert no_fuel.step(0.0, 0.0, True, True).clamped_fuel is False
    frozen = CommandGate(CommandLimits(5.0, 5.0, 0.0, 0.0), T)
    out = _run(frozen, 3, 1.0, -1.0)
    assert [(o.fuel_offset, o.vigv_offset, o.clamped_fuel, o.clamped_vigv) for o in out] == [(0.0, 0.0, True, True)] * 3


def test_no_written_step_is_ever_larger_than_the_rate_limit():
    rng = random.Random(5)
    gate = CommandGate(LIMITS, T)
    fuel_max, vigv_max = gate.step_max
    assert (fuel_max, vigv_max) == pytest.approx((0.2, 2.0))
    last = (0.0, 0.0)                                  # what the plant was last told while gt was active
    for _ in range(2000):
        out = gate.step(rng.uniform(-8, 8), rng.uniform(-8, 8), rng.random() > 0.05, rng.random() > 0.05)
        if out.active:
            assert abs(out.fuel_offset - last[0]) <= fuel_max * (1 + 1e-9)
            assert abs(out.vigv_offset - last[1]) <= vigv_max * (1 + 1e-9)
            assert abs(out.fuel_offset) <= 5.0 and abs(out.vigv_offset) <= 5.0
        last = (out.fuel_offset, out.vigv_offset) if out.active else (0.0, 0.0)
    assert gate.counts.drops > 50 and gate.counts.active_steps > 1500


@pytest.mark.parametrize("limits, period, kwargs, match", [
    (CommandLimits(-1.0, 5.0, 2.0, 20.0), T, {}, "limits.fuel_offset_pct"),
    (CommandLimits(5.0, math.nan, 2.0, 20.0), T, {}, "limits.vigv_offset_deg"),
    (CommandLimits(5.0, 5.0, math.inf, 20.0), T, {}, "limits.fuel_rate_pct_per_s"),
    (None, T, {}, "limits.fuel_offset_pct"),
    (LIMITS, 0.0, {}, "sample_period_s"), (LIMITS, -0.1, {}, "sample_period_s"), (LIMITS, math.nan, {}, "sample_period_s"),
    (LIMITS, T, {"max_request_age_s": 0.0}, "max_request_age_s"),
    (LIMITS, T, {"heartbeat_start": -1}, "UInt32"), (LIMITS, T, {"heartbeat_start": HEARTBEAT_MODULO}, "UInt32"),
])
def test_settings_that_cannot_work_are_refused(limits, period, kwargs, match):
    with pytest.raises(PlantError, match=match):
        CommandGate(limits, period, **kwargs)
