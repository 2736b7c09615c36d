"""The soak with faults, short (see tests/bench/soak.py; bench_soak runs it for 24 simulated hours):
the whole graph in lockstep with the recorder on and the outer loop ACTIVE while ident, control and
the recorder are killed (-9) and restarted, the load leaves the identified range once and the valve
fault comes on. Nothing recorded is lost outside the recorder's own downtime, every restarted node
is back (control ACTIVE again, ident with its baseline), no healthy window is flagged and the fault is
detected with the outer loop ACTIVE."""
from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from soak import SoakConfig, run_soak  # noqa: E402


#: 1.4 simulated hours: the experiment and the baseline (~0.25-0.35 h), the three kills and the excursion within
#: the next 30 % (each restart is back within ~200 simulated seconds at 20x, the excursion's FALLBACK lasts
#: ~350 s), then two whole 4096-sample windows with the outer loop ACTIVE and no fault (a window can be refused,
#: e.g. for a sample past the model's grid: one of them is to be judged healthy), the fault at 62 % and more than
#: three windows (two whole ones after the onset, plus a fit) with the fault on. The kills and the excursion run
#: at up to 20x, where the recorder keeps up: a controller killed -9 cannot resend a command a reader that is
#: behind has not taken yet. The stretches without them run as fast as lockstep goes (the same samples at any
#: pace).
SHORT = SoakConfig(sim_hours=1.4, kills=3, excursions=1, seed=3, events_until=0.3, fault_at=0.62,
                   wall_timeout_s=900.0, quiet_real_time_factor=0.0)


def test_soak_with_kills_and_fault(tmp_path):
    r = run_soak(SHORT, work=tmp_path)
    assert r["sim_hours"] >= SHORT.sim_hours - 0.01, r
    assert r["restarts"] == {"sim": 0, "ident": 1, "control": 1, "recorder": 1}, r
    assert r["lost_samples"] == 0, r
    # every topic, the restarted nodes' status, commands, verdicts and /diagnostics included (transient-local
    # publishers: the recorder gets what they sent before it matched them): nothing lost outside the
    # recorder's own downtime
    lost = r["lost_messages"]
    assert set(lost) >= {"/gt/excitation", "/gt/truth", "/gt/outer_loop", "/gt/ident/valve_health",
                         "/gt/ident/hammerstein", "/gt/ident/plant", "/gt/control/status", "/diagnostics"}, lost
    assert all(v == 0 for v in lost.values()), (lost, r["lost_detail"], r["events"])
    # the probe really saw the restarted controller's commands (the check above is not vacuous)
    assert r["lost_detail"]["/gt/outer_loop (probe)"]["received"] > 0.9 * r["samples"], r["lost_detail"]
    assert r["control_back_active"] == 1, r
    assert r["fallbacks"] >= 1 and r["fallbacks_bumpless"] >= 1, r["fallback_episodes"]
    assert r["baseline_restored"] is True, r
    # the outer loop is ACTIVE all along, on a family identified at the signals' rate: its fuel path is
    # inside ident's known loop, so the valve is judged: never falsely flagged before the fault, flagged after
    assert r["false_fault_verdicts"] == 0 and r["healthy_before_fault"] >= 1, r
    assert r["fault_detected"] is True, r
    assert r["sim_summary"]["partner_lost"] >= 1 and r["sim_summary"]["partner_back"] >= 1, r["sim_summary"]
    # a dead controller's command ramps out: no step in the fuel demand larger than normal operation's
    assert not math.isnan(r["max_fuel_step_at_control_kill_pct"])
    assert r["max_fuel_step_at_control_kill_pct"] <= 2.0 * r["fuel_step_p999_pct"] + 0.05, r
    # (memory growth needs the long run: bench_soak; an hour is mostly warm-up)
