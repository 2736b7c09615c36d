"""gt_sim.status and gt_sim.messages: the simulator node's /diagnostics content, run summary and the messages of a
sample, built without a ROS node."""
from __future__ import annotations

import math

import pytest

from gt_sim import scenario as sc
from gt_sim.lockstep import LockstepBook
from gt_sim.messages import sample_messages, stamp
from gt_sim.simulator import Simulator
from gt_sim.status import Health, diagnostic_values, growth_values, health, partner_state, run_summary


def _sim(**params) -> Simulator:
    return Simulator(sc.config_from_parameters({**sc.PARAMETER_DEFAULTS, **params}))


def test_health_levels_in_order_of_precedence():
    assert health(True, True, "simulation error: boom", 3) == Health("ERROR", "simulation error: boom")
    assert health(True, False, "done", 0) == Health("OK", "running")     # finished without an error
    assert health(False, True, "lockstep partner lost", 3) == Health("WARN", "lockstep partner lost")
    assert health(False, False, "", 2) == Health(
        "WARN", "lockstep: 2 outer-loop command(s) late, went on with the last command")
    assert health(False, False, "", 0) == Health("OK", "running")


def test_partner_state():
    assert partner_state(False, True) == "n/a"
    assert partner_state(True, True) == "lost"
    assert partner_state(True, False) == "ok"


def test_diagnostic_values_of_a_constant_fault_and_of_a_growing_deposit():
    sim = _sim(fault_enabled=True, fault_scale=1.5)
    sim.step()
    book = LockstepBook()
    book.timed_out(1)
    values = diagnostic_values(sim, 1, 0.1, 0.05, book, "ok")
    assert values == {"sample_index": "1", "sim_time_s": "0.10", "real_time_factor": "2.0",
                      "load_fraction": "0.700", "fault_scale": "1.500", "excitation": "off",
                      "lockstep_timeouts_total": "1", "lockstep_partner": "ok", "partner_lost_total": "1",
                      "partner_back_total": "0"}
    assert growth_values(sim) == {}
    grow = _sim(fault_enabled=True, fault_scale=0.0, fault_growth_per_day=0.025, fault_days_per_hour=240.0)
    for _ in range(600):
        grow.step()
    assert growth_values(grow) == {"deposit_day": f"{59.9 * 240.0 / 3600.0:.2f}", "deposit_growth_per_day": "0.025",
                                   "deposit_days_per_hour": "240"}
    assert list(diagnostic_values(grow, 600, 60.0, 1.0, book, "n/a"))[5:8] == [
        "deposit_day", "deposit_growth_per_day", "deposit_days_per_hour"]
    assert diagnostic_values(_sim(), 0, 0.0, 1.0, book, "n/a")["fault_scale"] == "off"


def test_run_summary_figures():
    book = LockstepBook()
    for lat in (0.001, 0.002, 0.003):
        book.answered(lat)
    s = run_summary(30, 3.0004, 1.5, book)
    assert s == {"samples": 30, "sim_s": 3.0, "wall_s": 1.5, "rtf": 2.0, "latency_p50_ms": 2.0,
                 "latency_p99_ms": 3.0, "lockstep_timeouts": 0, "partner_lost": 0, "partner_back": 0}
    assert math.isnan(run_summary(0, 0.0, 1.0, LockstepBook())["latency_p50_ms"])


def test_stamp_rounds_to_the_nanosecond():
    m = sample_messages(_sim().step(), 0, 0.0, "u", 0.1, False, None).signals
    stamp(m, 12.3456789012)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 345678901)


def test_the_messages_of_a_sample_share_one_header():
    sim = _sim(fault_enabled=True, fault_scale=2.0, excitation_r_e_amp_pct=1.0)
    s = sim.step()
    msgs = sample_messages(s, 7, 1.25, "unit2", 0.1, sim.excitation.active, sim.deposit_scale)
    sig, exc, tr = msgs.signals, msgs.excitation, msgs.truth
    assert (sig.header.stamp.sec, sig.header.stamp.nanosec, sig.header.frame_id) == (1, 250_000_000, "unit2")
    assert exc.header == sig.header and tr.header == sig.header and msgs.clock.clock == sig.header.stamp
    assert sig.sample_index == exc.sample_index == tr.sample_index == 7
    assert sig.sample_period_s == 0.1
    assert sig.speed_ref_pct == pytest.approx(s.speed_ref + s.r_e) and sig.t5_k == s.t5
    assert sig.fuel_demand_pct == s.fuel_demand and sig.t_gpthrust_k == s.t_gpthrust
    assert exc.active and (exc.r_e_pct, exc.u_e1_pct, exc.u_e2_deg, exc.omega_d_mw) == (s.r_e, s.u_e1, s.u_e2,
                                                                                         s.omega_d)
    assert (tr.w, tr.f0_u, tr.delta_f) == (s.w, s.f0_u, s.delta_f)
    assert tr.fault_active and tr.fault_scale == 2.0
    off = sample_messages(s, 7, 1.25, "unit2", 0.1, False, None)
    assert not off.truth.fault_active and off.truth.fault_scale == 0.0 and not off.excitation.active
