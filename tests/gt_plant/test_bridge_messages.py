"""The bridge's messages from rows (gt_plant.bridge_messages) and its parameter settings (gt_plant.bridge_params):
fields by the profile, NaN for Bad and unread values, stamps, the applied command's mode, the exports."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from gt_interfaces.msg import OuterLoopCommand, ValveHealth

from gt_plant.bridge_messages import (alarm_text, applied_msg, clock_msg, excitation_msg,
                                      export_values, signals_msg, topic_fields, unread_roles, verdict_text)
from gt_plant.bridge_params import BRIDGE_PARAMETERS, UNIT_PROFILE, settings
from gt_plant.errors import PlantError
from gt_plant.sampler import Assembler
from gt_unit.profile import parse_profile

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "gt_sim" / "profiles" / "gt_sim.yaml"


def profile_doc() -> dict:
    return yaml.safe_load(SHIPPED.read_text())


@pytest.fixture(scope="module")
def profile():
    return parse_profile(profile_doc(), str(SHIPPED))


def one_row(profile, values: dict, status: dict | None = None, ts: float = 1_700_000_000.25):
    a = Assembler(tuple(profile.opcua.read), profile.sample_period_s)
    status = status or {}
    a.sample(ts, {r: (v, status.get(r, 0)) for r, v in values.items()})
    (row,) = a.ready()
    return row


def test_topic_fields_follow_the_profile(profile):
    f = topic_fields(profile)
    assert f.signals["speed"] == "n_gp_pct" and f.signals["fuel_command"] == "fuel_demand_pct"
    assert f.excitation == {"speed_excitation": "r_e_pct", "fuel_excitation": "u_e1_pct",
                            "vigv_excitation": "u_e2_deg", "load_disturbance": "omega_d_mw",
                            "excitation_active": "active"}
    assert len(f.signals) + len(f.excitation) == len(profile.opcua.read) == 17
    assert unread_roles(profile) == ()


def test_signals_carry_values_stamp_and_nan_for_bad_and_unread(profile):
    doc = profile_doc()
    for role in ("t5", "p2"):
        del doc["opcua"]["read"][role]
    prof = parse_profile(doc, str(SHIPPED))
    assert unread_roles(prof) == ("p2", "t5")
    values = {r: 10.0 + i for i, r in enumerate(prof.opcua.read)}
    row = one_row(prof, values, status={"speed_ref": 0x80000000, "load_power": 0x40000000})
    m = signals_msg(row, topic_fields(prof), "unit7", 0.1)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1_700_000_000, 250_000_000)
    assert m.header.frame_id == "unit7" and m.sample_index == 0 and m.sample_period_s == 0.1
    assert m.n_gp_pct == values["speed"] and m.fuel_demand_pct == values["fuel_command"]
    assert math.isnan(m.speed_ref_pct)            # Bad
    assert math.isnan(m.load_power_mw)            # Uncertain, read as bad by default
    assert math.isnan(m.t5_k) and math.isnan(m.p2_kpa)   # not read from the plant: NaN, never 0
    assert row.bad == ("speed_ref", "load_power")


def test_excitation_shares_the_header_and_reads_the_flag(profile):
    values = {r: 1.5 for r in profile.opcua.read}
    values["excitation_active"] = 1.0
    row = one_row(profile, values)
    f = topic_fields(profile)
    sig = signals_msg(row, f, "gt_sim", 0.1)
    e = excitation_msg(row, f, sig.header)
    assert e.header == sig.header and e.sample_index == sig.sample_index
    assert e.active is True and e.u_e1_pct == 1.5 and e.omega_d_mw == 1.5
    values["excitation_active"] = 0.0
    assert excitation_msg(one_row(profile, values), f, sig.header).active is False
    bad = one_row(profile, values | {"excitation_active": 1.0}, status={"excitation_active": 0x80000000})
    assert excitation_msg(bad, f, sig.header).active is False


def test_applied_answers_the_previous_index_with_its_mode():
    m = applied_msg(41, 12.5, 0.0, 0.0, False, "u")
    assert m.sample_index == 41 and m.mode == OuterLoopCommand.MODE_BYPASS
    assert m.header.stamp.sec == 12 and m.header.stamp.nanosec == 500_000_000
    assert applied_msg(41, 12.5, 0.0, 0.0, True, "u").mode == OuterLoopCommand.MODE_ACTIVE
    # the plant still ramping its offset down after gt dropped its flag: the offset is applied
    assert applied_msg(41, 12.5, 0.3, 0.0, False, "u").mode == OuterLoopCommand.MODE_ACTIVE
    assert applied_msg(41, 12.5, math.nan, math.nan, False, "u").mode == OuterLoopCommand.MODE_BYPASS
    assert applied_msg(-1, 0.0, 0.0, 0.0, False, "u").sample_index == 0


def test_export_values_take_the_band_at_the_largest_change():
    v = ValveHealth(verdict=ValveHealth.VERDICT_FAULT, max_abs_delta_psi=0.031, argmax_u=42.5, tau=0.02,
                    window_start=8192, window_end=16384, reason="deposit")
    v.delta_psi = [0.001, -0.031, 0.01]
    v.band = [0.002, 0.007, 0.004]
    out = export_values(v, "unit7")
    text = alarm_text(v, "unit7")
    assert out == {"verdict": 1, "max_abs_dpsi": 0.031, "location_pct": 42.5, "band": 0.007, "message": text}
    assert "unit7" in text and "8192..16384" in text and "42.5 %" in text and "deposit" in text
    empty = ValveHealth(verdict=ValveHealth.VERDICT_NO_BASELINE)
    assert math.isnan(export_values(empty, "unit7")["band"])


def test_the_message_export_says_every_verdict_in_one_line_of_the_alarm_texts_shape():
    v = ValveHealth(verdict=ValveHealth.VERDICT_HEALTHY, max_abs_delta_psi=0.004, argmax_u=37.25, tau=0.02,
                    window_start=4096, window_end=12288, reason="within the band")
    text = export_values(v, "unit7")["message"]
    assert text == ("gt valve health HEALTHY on unit7: max |dPsi| 0.004 (tau 0.02) at 37.2 % valve span, "
                    "window samples 4096..12288: within the band")
    assert verdict_text(v, "unit7") == text and "\n" not in text
    for code, name in ((ValveHealth.VERDICT_NO_BASELINE, "NO_BASELINE"), (ValveHealth.VERDICT_INVALID, "INVALID")):
        v.verdict, v.reason = code, ""
        text = export_values(v, "unit7")["message"]
        assert text.startswith(f"gt valve health {name} on unit7: ") and text.endswith("window samples 4096..12288")
    v.verdict = ValveHealth.VERDICT_FAULT
    assert export_values(v, "unit7")["message"] == alarm_text(v, "unit7")


def test_clock_stamps_to_the_nanosecond():
    c = clock_msg(3.000000001)
    assert (c.clock.sec, c.clock.nanosec) == (3, 1)


def test_a_profile_the_bridge_cannot_serve_is_refused_with_the_reason(profile):
    doc = profile_doc()
    doc.pop("opcua")
    with pytest.raises(PlantError, match="no opcua: section"):
        topic_fields(parse_profile(doc, str(SHIPPED)))
    doc = profile_doc()
    doc["signals"]["t5"]["topic"] = "/gt/truth"
    with pytest.raises(PlantError, match=r"opcua.read.t5: .*/gt/truth"):
        topic_fields(parse_profile(doc, str(SHIPPED)))
    doc = profile_doc()
    doc["signals"]["t5"]["field"] = "t5_celsius"
    with pytest.raises(PlantError, match="TurbineSignals has no field 't5_celsius'"):
        topic_fields(parse_profile(doc, str(SHIPPED)))


def test_parameters_hold_no_secret_and_the_hold_time_defaults_to_the_watchdog():
    names = {p.name for p in (UNIT_PROFILE, *BRIDGE_PARAMETERS)}
    assert names == {"unit_profile", "connect_timeout_s", "command_max_age_s", "diagnostics_period_s"}
    assert UNIT_PROFILE.read_only
    defaults = {p.name: p.default for p in BRIDGE_PARAMETERS}
    assert settings(defaults, 1.5).command_max_age_s == 1.5
    assert settings(defaults | {"command_max_age_s": 0.3}, 1.5).command_max_age_s == 0.3
    assert settings(defaults, 1.5).connect_timeout_s == 4.0


def test_health_says_the_newest_trouble_since_the_last_report():
    from gt_plant.bridge_messages import bridge_health, diagnostic_values
    from gt_plant.session import SessionStats

    base = SessionStats(endpoint="opc.tcp://plant:4840", connected=True, connects=1, samples=100,
                        reason="controller not active")
    assert bridge_health(base, None) == ("OK", "connected to opc.tcp://plant:4840; not writing: controller not active")
    bad = SessionStats(**{**vars(base), "bad_samples": 3, "last_bad": "bad quality from the plant at X: speed"})
    level, msg = bridge_health(bad, base)
    assert level == "WARN" and msg.startswith("bad quality from the plant at X: speed") and "3 sample(s)" in msg
    assert bridge_health(bad, bad)[0] == "OK"                      # reported once, not for ever
    gap = SessionStats(**{**vars(base), "gaps": 1, "gap_samples": 12, "last_index": 412})
    assert bridge_health(gap, base) == ("WARN", "12 sample(s) missing in 1 gap(s) before sample 412")
    lost = SessionStats(**{**vars(base), "connected": False, "last_error": "refused"})
    assert bridge_health(lost, base) == ("WARN", "connection to opc.tcp://plant:4840 lost, reconnecting: refused")
    never = SessionStats(endpoint="opc.tcp://plant:4840", last_error="timed out")
    assert bridge_health(never, None) == ("ERROR", "cannot connect to opc.tcp://plant:4840: timed out")
    vals = diagnostic_values(SessionStats(**{**vars(base), "rate_fuel": 2, "limit_vigv": 1, "skew_offset_s": 0.0125}))
    assert vals["clamps"] == "3" and vals["clock_skew_s"] == "0.0125" and vals["connected"] == "True"
    assert vals["reconnects"] == "0" and "password" not in " ".join(vals)
