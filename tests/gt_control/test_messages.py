"""The control node's messages <-> the outer loop's objects, without rclpy: plants in, commands, status,
fuel path and /diagnostics out."""
from __future__ import annotations

import math
from dataclasses import asdict, replace
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from gt_interfaces.msg import GeneralizedPlant, OuterLoopCommand

from gt_control.controller_feed import ControllerFeed
from gt_control.messages import (command_msg, controller_msg, diagnostic_status, record_from_msg, signal_readers,
                                 stamp_s, status_msg)
from gt_control.plant_io import load_family
from gt_control.redesign import redesign
from gt_control.supervisor import Command, Measurement, Mode, OuterLoop, SupervisorConfig
from gt_unit.profile import ProfileError
from gt_unit.topics import FieldReader, resolve_profile

FAMILY = Path(__file__).resolve().parent / "data" / "live_family_demo6.json"
CFG = SupervisorConfig(u_max=(5.0, 5.0), rate_max=(20.0, 20.0), recover_s=0.0, schedule_step=0.02)


@pytest.fixture(scope="module")
def records():
    return load_family(FAMILY)


@pytest.fixture(scope="module")
def design(records):
    return redesign(records, 0.6, False, 0.1).design


def test_a_plant_message_is_its_record(records):
    r = records[2]
    m = GeneralizedPlant()
    for k, v in asdict(r).items():
        setattr(m, k, list(v) if isinstance(v, tuple) else v)
    assert record_from_msg(m) == r


def test_stamps_round_trip_to_the_nanosecond():
    out = command_msg(Command(0.0, (1.25, -0.5), Mode.ACTIVE, "", (1.0, 1.0)), 42, 12.3456789014)
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == (12, 345678901)
    assert stamp_s(out) == pytest.approx(12.345678901, abs=1e-12)
    assert (out.sample_index, out.fuel_pct, out.vigv_deg) == (42, 1.25, -0.5)
    assert out.mode == OuterLoopCommand.MODE_ACTIVE


def test_modes_have_their_codes():
    codes = {m: command_msg(Command(0.0, (0.0, 0.0), m, "", None), 0, 0.0).mode for m in Mode}
    assert codes == {Mode.BYPASS: OuterLoopCommand.MODE_BYPASS, Mode.ACTIVE: OuterLoopCommand.MODE_ACTIVE,
                     Mode.FALLBACK: OuterLoopCommand.MODE_FALLBACK}


def test_status_without_a_design_or_a_measurement():
    st = status_msg(Command(3.0, (0.0, 0.0), Mode.FALLBACK, "no model", None), True, None, None, 3.0)
    assert (st.mode, st.reason, st.enabled, list(st.sigma), list(st.command)) == (
        OuterLoopCommand.MODE_FALLBACK, "no model", True, [], [0.0, 0.0])
    assert math.isnan(st.design_load_fraction) and math.isnan(st.h2_norm) and math.isnan(st.hinf_norm)
    assert math.isnan(st.load_fraction) and st.header.stamp.sec == 3


def test_status_gives_the_norms_at_the_nearest_identified_load(design):
    cmd = Command(5.0, (0.5, 0.25), Mode.ACTIVE, "", (1.5, 0.75))
    st = status_msg(cmd, True, design, Measurement(5.0, (100.0,), 0.71), 5.0)
    near = next(s for s in design.sigmas if round(s.omega_bar, 1) == 0.7)
    assert st.hinf_norm == pytest.approx(near.hinf_scaled) and st.h2_norm == pytest.approx(design.h2.h2_norm)
    assert (st.design_load_fraction, st.load_fraction) == (pytest.approx(0.6003708), 0.71)
    assert list(st.sigma) == [1.5, 0.75] and list(st.command) == [0.5, 0.25]


def test_controller_message_carries_the_fuel_path(design):
    loop = OuterLoop(CFG, enabled=True)
    loop.set_model(design)
    y = float(design.schedule.at(0.6).y_bar[0])
    loop.tick(1.0, Measurement(1.0, (y,), 0.6))
    change = ControllerFeed(CFG).change(loop, 2, 0.6)
    p = change.path
    m = controller_msg(p, change.key, 17, 1.0)
    assert (m.design_id, m.point_id, m.sample_index, m.hold_factor, m.n_x) == (1, 1, 17, 2, p.n_x)
    assert list(m.a) == pytest.approx(p.a) and m.d == p.d and m.fuel_gain == p.gain
    assert m.vigv_gain == pytest.approx(p.vigv_gain)
    assert controller_msg(replace(p, vigv_gain=math.nan), change.key, 17, 1.0).vigv_gain == 0.0


def test_diagnostics_warn_only_while_enabled_in_fallback():
    loop = OuterLoop(CFG, enabled=False)
    values = {"plants": 0, "model": "no model", "samples": 3, "refused_plant_msgs": 1}
    st = diagnostic_status("/gt/control: outer loop", loop, values, None)
    assert (st.name, st.level, st.message) == ("/gt/control: outer loop", DiagnosticStatus.OK, "BYPASS: disabled")
    kv = {v.key: v.value for v in st.values}
    assert list(kv) == ["mode", "reason", "enabled", "plants", "model", "samples", "refused_plant_msgs", "command",
                        "vigv_authority", "vigv_guard"]
    assert kv == {"mode": "BYPASS", "reason": "disabled", "enabled": "False", "plants": "0", "model": "no model",
                  "samples": "3", "refused_plant_msgs": "1", "command": "", "vigv_authority": "1.00",
                  "vigv_guard": ""}
    loop.set_enabled(True)
    cmd = loop.tick(1.0, None)
    st = diagnostic_status("x", loop, values, cmd)
    assert (st.level, st.message) == (DiagnosticStatus.WARN, "FALLBACK: no model")
    assert {v.key: v.value for v in st.values}["command"] == "0.000 %, 0.000 deg"


def test_the_signal_readers_of_the_shipped_profile():
    y, load = signal_readers(resolve_profile("gt_sim"))
    assert isinstance(y, FieldReader) and (y.role, y.topic) == ("speed", "/gt/signals")
    assert (load.role, load.topic) == ("load_fraction", "/gt/signals")


def test_a_field_turbine_signals_lacks_is_refused():
    profile = resolve_profile("gt_sim")
    spec = profile.signal("speed")
    bad = replace(profile, signals={**profile.signals, "speed": replace(spec, field="no_such_field")})
    with pytest.raises(ProfileError, match="^signals.speed: the controller reads TurbineSignals on /gt/signals, "
                                           "which has no /gt/signals:no_such_field$"):
        signal_readers(bad)
