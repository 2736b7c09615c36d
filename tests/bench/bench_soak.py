"""Soak benchmark: the whole graph in lockstep for 24 simulated hours with the recorder on and the outer
loop ACTIVE, while ident, control and the recorder are killed (-9) and restarted at random moments and
the valve fault is switched on (see soak.py for the run and every figure).

    python tests/bench/bench_soak.py [--hours 24] [--kills 12] [--rate 10] [--rtf 20] [--quiet-rtf 40]

24 simulated hours at 20x take 72 wall minutes (plus start-up) on a 2-core machine; ``--rtf 40`` halves
that where the recorder keeps up (check the losses stay 0 with a short ``--hours 1`` first).  Progress goes
to stderr once a wall minute (simulated hours, pace, restarts, RSS, the next event).  A shorter ``--hours``
scales the whole plan (kills in the first 70 %, the fault at 60 %), and its memory slopes leave out
each lifetime's first 20 % (at least 0.3 h) as warm-up, so they come from a short span: ``rss_slope_span_h``
says how long; ``complete`` says whether the simulated time asked for was reached.

Last stdout line, one JSON object: sim_hours, lost_samples (goal 0), lost_messages per topic (goal 0),
rss_growth_mb_per_sim_hour per node (goal <= 2), restarts, fallbacks / fallbacks_bumpless,
control_back_active, baseline_restored, fault_detected, wall_s, rtf.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
for p in (HERE, ROOT / "tests", ROOT / "ros2_ws" / "tools", *(ROOT / n for n in ("gt_ros", "gt_sim", "gt_ident", "gt_control",
                                                                                  "gt_bringup"))):
    sys.path.insert(0, str(p))

from soak import SoakConfig, run_soak  # noqa: E402


def _interrupt(signum, frame):  # noqa: ARG001 - a SIGTERM still stops every node it started
    raise KeyboardInterrupt("SIGTERM")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--kills", type=int, default=12)
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--rtf", type=float, default=20.0, help="lockstep, at most this fast (the recorder must keep up)")
    ap.add_argument("--quiet-rtf", type=float, default=None,
                    help="the pace before the first and after the last kill or excursion (default: --rtf)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--work", default=None, help="folder for bags and logs (default: a new temp folder)")
    a = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)
    t0 = time.monotonic()
    r = run_soak(SoakConfig(sim_hours=a.hours, kills=a.kills, rate_hz=a.rate, seed=a.seed, excursions=3,
                            real_time_factor=a.rtf, quiet_real_time_factor=a.quiet_rtf, wall_timeout_s=6 * 3600.0),
                 work=a.work)
    r["wall_s"] = round(time.monotonic() - t0, 1)
    r["rtf"] = round(r["sim_hours"] * 3600.0 / r["wall_s"], 1)
    # a shortened or cut run says so: the hours asked for, and whether the sim got there
    r["hours_requested"] = a.hours
    r["complete"] = bool(r["sim_hours"] >= a.hours - 0.005)   # sim_hours is rounded to 3.6 s
    r["rtf_cap"] = a.rtf
    r["quiet_rtf_cap"] = a.quiet_rtf
    r["rtf_sim"] = r.get("sim_summary", {}).get("rtf")     # the sim's own pace (rtf above includes start-up)
    return r


if __name__ == "__main__":
    print(json.dumps(main()))
