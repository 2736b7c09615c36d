"""gt_sim.dcs.DcsGate: the plant follows gt's offsets only while active, permitted and watched; otherwise it
ramps them to zero by itself, never by a step larger than the ramp limit.

Limits of the examples: 5 % fuel, 5 deg VIGV, 2 %/s and 20 deg/s, 10 Hz (0.2 % and 2 deg per sample), a
heartbeat timeout of 1 s. Expected applied offsets are written out sample by sample.
"""
from __future__ import annotations

import math
import random

import pytest

from gt_plant.errors import PlantError
from gt_sim.dcs import DcsGate, DcsOutput
from gt_unit.opcua import CommandLimits

T = 0.1
LIMITS = CommandLimits(fuel_offset_pct=5.0, vigv_offset_deg=5.0, fuel_rate_pct_per_s=2.0, vigv_rate_deg_per_s=20.0)
_COUNT = object()


class Plant:
    """Drives a DcsGate sample by sample at t = k / 10 with a bridge's heartbeat (k + 1 unless given)."""

    def __init__(self, limits: CommandLimits = LIMITS, timeout: float = 1.0) -> None:
        self.gate = DcsGate(limits, T, timeout)
        self.k = 0

    def step(self, fuel=0.0, vigv=0.0, active=True, permissive=True, heartbeat=_COUNT) -> DcsOutput:
        out = self.gate.step(self.k / 10, fuel, vigv, active, permissive, self.k + 1 if heartbeat is _COUNT else heartbeat)
        self.k += 1
        return out

    def run(self, n: int, **kw) -> list[DcsOutput]:
        return [self.step(**kw) for _ in range(n)]


def _fuel(outs):
    return [o.applied_fuel for o in outs]


def _vigv(outs):
    return [o.applied_vigv for o in outs]


def test_the_first_heartbeat_is_no_change_then_the_written_offsets_are_followed_at_the_rate_limits():
    p = Plant()
    first = p.step(1.0, 3.0)
    assert (first.applied_fuel, first.following, first.reason) == (0.0, False, "heartbeat never changed")
    outs = p.run(6, fuel=1.0, vigv=3.0)
    assert _fuel(outs) == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0, 1.0], abs=1e-12)
    assert _vigv(outs) == pytest.approx([2.0, 3.0, 3.0, 3.0, 3.0, 3.0], abs=1e-12)
    assert outs[-1].applied_fuel == 1.0                    # ends on the written value exactly
    assert all(o.following and o.reason == "following" and not o.clamped for o in outs)
    assert (outs[0].fuel_offset, outs[0].vigv_offset) == (outs[0].applied_fuel, outs[0].applied_vigv)


def test_written_offsets_beyond_the_limits_are_clamped_and_negative_ones_follow_too():
    p = Plant()
    p.step()
    outs = p.run(27, fuel=8.0, vigv=-8.0)
    assert _fuel(outs)[:3] == pytest.approx([0.2, 0.4, 0.6]) and _fuel(outs)[24:] == pytest.approx([5.0] * 3)
    assert _vigv(outs)[:4] == pytest.approx([-2.0, -4.0, -5.0, -5.0])
    assert max(abs(f) for f in _fuel(outs)) <= 5.0 and min(_vigv(outs)) >= -5.0
    assert all(o.clamped and o.reason == "following, clamped to the limits" for o in outs)


def test_losing_the_permissive_mid_ramp_ramps_to_zero_from_where_it_was():
    p = Plant()
    p.step()
    up = p.run(3, fuel=2.0, vigv=5.0)
    down = p.run(4, fuel=2.0, vigv=5.0, permissive=False)
    assert _fuel(up) == pytest.approx([0.2, 0.4, 0.6]) and _vigv(up) == pytest.approx([2.0, 4.0, 5.0])
    assert _fuel(down) == pytest.approx([0.4, 0.2, 0.0, 0.0]) and _vigv(down) == pytest.approx([3.0, 1.0, 0.0, 0.0])
    assert all(not o.following and o.reason == "permissive off" for o in down)
    assert p.gate.drops == 1


def test_gt_dropping_its_active_flag_ramps_to_zero_and_every_reason_is_given():
    p = Plant()
    p.step()
    p.run(2, fuel=-1.0)
    outs = p.run(3, fuel=-1.0, active=False, permissive=False)
    assert _fuel(outs) == pytest.approx([-0.2, 0.0, 0.0])
    assert outs[0].reason == "gt not active; permissive off"


@pytest.mark.parametrize("active", [1, "true", None, False])
def test_only_true_is_active(active):
    p = Plant()
    p.step()
    out = p.step(1.0, 1.0, active=active)
    assert not out.following and out.applied_fuel == 0.0 and out.reason == "gt not active"


def test_a_heartbeat_unchanged_for_exactly_the_timeout_has_stalled():
    p = Plant()
    p.step(heartbeat=7)                                   # t = 0.0: first value seen
    outs = [p.step(1.0, 0.0, heartbeat=8) for _ in range(11)]   # changed at t = 0.1, then frozen
    assert [o.following for o in outs] == [True] * 10 + [False]     # t = 1.0 (0.9 s) follows, t = 1.1 (1.0 s) not
    assert outs[-1].reason == "heartbeat stalled for 1.000 s (timeout 1 s)"
    assert _fuel(outs)[:6] == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0, 1.0])
    assert _fuel(outs)[10] == pytest.approx(0.8)
    tail = p.run(5, fuel=1.0, heartbeat=8)
    assert _fuel(tail) == pytest.approx([0.6, 0.4, 0.2, 0.0, 0.0])


def test_a_heartbeat_coming_back_mid_ramp_down_is_bumpless_from_the_current_value():
    p = Plant()
    p.step(heartbeat=0)
    up = [p.step(2.0, 0.0, heartbeat=1) for _ in range(10)]       # t = 0.1 .. 1.0: follows up to 2.0
    stalled = [p.step(2.0, 0.0, heartbeat=1) for _ in range(3)]   # t = 1.1 .. 1.3: stalled, ramping down
    back = [p.step(2.0, 0.0, heartbeat=2 + i) for i in range(4)]  # t = 1.4 ..: moving again
    assert _fuel(up) == pytest.approx([0.2 * (i + 1) for i in range(10)])
    assert _fuel(stalled) == pytest.approx([1.8, 1.6, 1.4])
    assert _fuel(back) == pytest.approx([1.6, 1.8, 2.0, 2.0])
    assert all(o.following for o in back)


def test_the_heartbeat_wrapping_at_2_to_the_32_is_a_change():
    p = Plant()
    beats = [4294967293, 4294967294, 4294967295, 0, 1, 2]
    outs = [p.step(1.0, 0.0, heartbeat=b) for b in beats]
    assert [o.following for o in outs] == [False, True, True, True, True, True]


def test_a_heartbeat_that_goes_back_still_counts_as_a_change():
    p = Plant()
    outs = [p.step(1.0, 0.0, heartbeat=b) for b in (41, 42, 0, 1)]   # a restarted bridge counts from 0
    assert [o.following for o in outs] == [False, True, True, True]


@pytest.mark.parametrize("bad", [None, math.nan, "5", True, 5.0])
def test_an_unreadable_heartbeat_is_no_change(bad):
    p = Plant()
    assert p.step(1.0, 0.0, heartbeat=bad).reason == f"heartbeat unreadable ({bad!r})"
    p.step(1.0, 0.0, heartbeat=1)                       # t = 0.1: first value
    assert p.step(1.0, 0.0, heartbeat=2).following     # t = 0.2: changed
    outs = [p.step(1.0, 0.0, heartbeat=bad) for _ in range(10)]   # t = 0.3 .. 1.2: nothing readable
    assert [o.following for o in outs] == [True] * 9 + [False]
    assert outs[-1].reason.startswith("heartbeat stalled for 1.000 s")


@pytest.mark.parametrize("fuel, vigv", [(math.nan, 1.0), (1.0, math.inf), (None, 1.0), ("1.0", 1.0), (True, 0.0)])
def test_non_finite_written_offsets_are_not_followed_and_both_ramp_to_zero(fuel, vigv):
    p = Plant()
    p.step()
    p.run(3, fuel=1.0, vigv=3.0)                          # applied 0.6 and 3.0
    outs = p.run(3, fuel=fuel, vigv=vigv)
    assert _fuel(outs) == pytest.approx([0.4, 0.2, 0.0]) and _vigv(outs) == pytest.approx([1.0, 0.0, 0.0])
    assert outs[0].reason == f"written offsets not finite (fuel {fuel!r}, vigv {vigv!r})"


def test_a_zero_limit_applies_nothing_and_a_zero_rate_never_moves():
    p = Plant(CommandLimits(0.0, 5.0, 2.0, 20.0))
    p.step()
    outs = p.run(3, fuel=1.0, vigv=1.0)
    assert _fuel(outs) == [0.0, 0.0, 0.0] and _vigv(outs) == pytest.approx([1.0, 1.0, 1.0])
    assert all(o.following and o.clamped for o in outs)
    q = Plant(CommandLimits(5.0, 5.0, 0.0, 0.0))
    q.step()
    outs = q.run(3, fuel=1.0, vigv=-1.0)
    assert _fuel(outs) == [0.0, 0.0, 0.0] and _vigv(outs) == [0.0, 0.0, 0.0]


def test_no_applied_step_is_ever_larger_than_the_ramp_limit():
    rng = random.Random(9)
    p = Plant()
    fuel_max, vigv_max = p.gate.step_max
    assert (fuel_max, vigv_max) == pytest.approx((0.2, 2.0))
    last, beat = (0.0, 0.0), 0
    for _ in range(3000):
        beat += rng.random() > 0.08                      # the heartbeat sometimes stalls for a while
        written = rng.choice([rng.uniform(-9, 9), math.nan, 0.0])
        out = p.step(written, rng.uniform(-9, 9), rng.random() > 0.03, rng.random() > 0.03, heartbeat=beat)
        assert abs(out.applied_fuel - last[0]) <= fuel_max * (1 + 1e-9)
        assert abs(out.applied_vigv - last[1]) <= vigv_max * (1 + 1e-9)
        assert abs(out.applied_fuel) <= 5.0 and abs(out.applied_vigv) <= 5.0
        last = (out.applied_fuel, out.applied_vigv)
    assert 100 < p.gate.drops < 1500


def test_time_going_back_or_not_finite_is_refused():
    gate = DcsGate(LIMITS, T, 1.0)
    gate.step(5.0, 0.0, 0.0, True, True, 1)
    gate.step(5.0, 0.0, 0.0, True, True, 2)              # the same time again is allowed
    with pytest.raises(PlantError, match="t_s must be a finite time not before the previous step"):
        gate.step(4.9, 0.0, 0.0, True, True, 3)
    with pytest.raises(PlantError, match="t_s"):
        gate.step(math.nan, 0.0, 0.0, True, True, 3)


@pytest.mark.parametrize("limits, period, timeout, match", [
    (CommandLimits(-1.0, 5.0, 2.0, 20.0), T, 1.0, "limits.fuel_offset_pct"),
    (CommandLimits(5.0, 5.0, 2.0, math.nan), T, 1.0, "limits.vigv_rate_deg_per_s"),
    (None, T, 1.0, "limits.fuel_offset_pct"),
    (LIMITS, 0.0, 1.0, "sample_period_s"), (LIMITS, math.inf, 1.0, "sample_period_s"),
    (LIMITS, T, 0.0, "heartbeat_timeout_s"), (LIMITS, T, -1.0, "heartbeat_timeout_s"),
    (LIMITS, T, None, "heartbeat_timeout_s"),
])
def test_settings_that_cannot_work_are_refused(limits, period, timeout, match):
    with pytest.raises(PlantError, match=match):
        DcsGate(limits, period, timeout)
